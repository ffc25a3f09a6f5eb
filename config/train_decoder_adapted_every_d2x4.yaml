# The default's decoder adapted to its single step (docs/training.md section 36): the shipped
# shuffle4 decoder of radarsfd-cpu-fast-every-d2x4 (D), trained on, as input, the latents D's U-Net
# predicts in one step from the radar of every 4th training frame, with as target the lidar
# itself (squared error, the lidar's occupied pixels counting twice: train_decoder.weighted_mse).
# The L1 to the autoencoder's decoder on the lidar's own latents stays, so clean latents keep
# decoding as before. The U-Net, vae and radar encoder are D's and stay frozen.
#   radarsfd train-decoder --config config/train_decoder_adapted_every_d2x4.yaml --build-cache-only --max-minutes 60
#   radarsfd train-decoder --config config/train_decoder_adapted_every_d2x4.yaml [--resume]   # -> runs/decoder_adapted_every_d2x4/best
#   radarsfd train-decoder --config config/train_decoder_adapted_every_d2x4.yaml --assemble runs/cand36_A
base: train_decoder_cpu.yaml
run_dir: runs/decoder_adapted_every_d2x4
data:
  every: 4              # 4,779 training pairs, no mirror; validation: the trainer's 200 frames
teacher:
  path: models/radarsfd-cpu-fast-every-d2x4
model:
  preset: shuffle4
  init: pretrained
  pretrained_path: models/radarsfd-cpu-fast-every-d2x4/decoder
training:
  batch_size: 8
  lr: 1.0e-4
  warmup_steps: 50
  max_steps: 100000
  max_minutes: 30
  threads: 2
  lidar_latent_weight: 1.0
  occupied_weight: 2.0          # as the shipped decoder's distillation
  predicted_latent_weight: 0.0  # no pull back to the old decoding of the single step's latents
  predicted_target_weight: 1.0
  target_occupied_weight: 2.0
  val_every_steps: 500
  checkpoint_every_steps: 250
validation:
  thresholds: [0.0005, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7]
  criterion: cd+mhd
