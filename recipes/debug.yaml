# Tiny, seconds-long denoiser run on a few RadarHD pairs (tests, smoke checks): the default recipe's
# denoiser stage with a random tiny autoencoder and U-Net.
base: default/02_denoiser.yaml
run_dir: runs/debug
data:
  max_train_pairs: 16
  max_val_frames: 2
autoencoder:
  path: null
  preset: tiny               # random autoencoder: no train-autoencoder run needed
latent_cache:
  dir: null                  # RUN_DIR/latent_cache
  batch_size: 8
model:
  unet:
    preset: tiny
training:
  batch_size: 4
  max_steps: 4
  warmup_steps: 2
  val_every_steps: 2
  checkpoint_every_steps: 2
  log_every: 1
  threads: null
validation:
  thresholds: [0.3, 0.5]
  batch_size: 2
