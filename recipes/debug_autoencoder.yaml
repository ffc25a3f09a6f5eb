# Seconds-long smoke run of train-autoencoder (tests).
base: default/01_autoencoder.yaml
run_dir: runs/ae_debug
data:
  max_train_pairs: 16
  max_val_frames: 2
model:
  preset: tiny
training:
  batch_size: 2
  max_steps: 4
  max_minutes: null
  val_every_steps: 2
  checkpoint_every_steps: 2
  log_every: 1
  threads: null
