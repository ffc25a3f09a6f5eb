# A cheaper radar encoder for radarsfd-cpu-s-fastdec: the vae encoder's full-resolution level (conv +
# one block of three 3x3 convs over 256x64 pixels) as PixelUnshuffle(2) + a two-conv stem at 128x32,
# one block instead of two at 128x32, the later levels copied from the vae encoder; distilled
# against the frozen radar latent and the frozen U-Net's single-step latent on every 4th training
# frame and its mirror (11,400 radar BEVs; no cache, the teacher encoder runs in the loop).
#   radarsfd train-radar-encoder --config config/train_radar_encoder_cpu.yaml [--resume]   # -> runs/radar_encoder_cpu/best
#   radarsfd train-radar-encoder --config config/train_radar_encoder_cpu.yaml --assemble models/NEW
run_dir: runs/radar_encoder_cpu
seed: 0
data:
  source: radarhd
  every: 4
  mirror: true
  val_every: 10
  max_val_frames: 200   # the 200 validation frames the decoder and denoiser runs score
  lidar_target: binary
teacher:
  path: models/radarsfd-cpu-s-fastdec
model:
  preset: unshuffle2_lite
  init: levels
training:
  batch_size: 16
  lr: 3.0e-4
  warmup_steps: 100
  max_steps: 3000
  max_minutes: 75
  latent_weight: 1.0
  predicted_latent_weight: 1.0
  ema_decay: 0.0
  autocast: none
  threads: 1
  log_every: 20
  val_every_steps: 250
  checkpoint_every_steps: 250
validation:
  thresholds: [0.001, 0.002, 0.005, 0.01, 0.02]   # the teacher's threshold is 0.001
  batch_size: 8
