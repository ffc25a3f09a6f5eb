# Stage 4: a cheaper radar encoder (preset unshuffle2_stem): the vae encoder's full-resolution level
# replaced by PixelUnshuffle(2) + a two-conv stem at 128x32, no block there, the later levels copied
# from the vae encoder. Distilled against the frozen radar latent and the frozen U-Net's single-step
# latent on every 4th training frame and its mirror (no cache: the teacher encoder runs in the loop).
#   radarsfd train-radar-encoder --config recipes/default/04_radar_encoder.yaml [--resume]   # -> runs/radar_encoder_cpu_stem/best
#   radarsfd train-radar-encoder --config recipes/default/04_radar_encoder.yaml --assemble runs/radarsfd-cpu-s-fastenc
run_dir: runs/radar_encoder_cpu_stem
seed: 0
data:
  source: radarhd
  every: 4
  mirror: true
  val_every: 10
  max_val_frames: 200
  lidar_target: binary
teacher:
  path: runs/radarsfd-cpu-s-fastdec   # stage 3's model: its vae encoder is distilled, the rest stays frozen
model:
  preset: unshuffle2_stem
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
