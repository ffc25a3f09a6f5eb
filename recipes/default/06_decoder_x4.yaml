# Stage 6: the cheapest decoder (preset shuffle4): stage 2's decoder's first two levels, then a 3x3
# conv 16 -> 16 at 64x128 and PixelShuffle(4) (no 128x256 level, no full-resolution stage). Its head
# cannot be folded, so it starts random (init levels). A plain L1 from a random head collapses to an
# empty BEV; the teacher's occupied pixels (output > occupied_level) count occupied_weight times.
# Stages 7 and 8 continue this run at a lower weight and learning rate.
#   radarsfd train-decoder --config recipes/default/06_decoder_x4.yaml     # -> runs/decoder_cpu_x4_weighted5/best
run_dir: runs/decoder_cpu_x4_weighted5
seed: 0
data:
  source: radarhd
  every: 16
  val_every: 10
  max_val_frames: 200
  lidar_target: binary
teacher:
  path: runs/cpu_default/best    # stage 2's pipeline, as in stage 3
decoder_latents:
  dir: cache/decoder_latents
  batch_size: 8
model:
  preset: shuffle4
  init: levels
training:
  batch_size: 4
  lr: 1.0e-3
  warmup_steps: 100
  max_steps: 3000
  max_minutes: 10
  latent_crop: [16, 32]
  lidar_latent_weight: 1.0
  predicted_latent_weight: 1.0
  occupied_weight: 5.0     # at 20 the student over-fills (MHD 0.02-0.03 m above the teacher's)
  occupied_level: 0.05
  ema_decay: 0.0
  autocast: none
  threads: 1
  log_every: 20
  val_every_steps: 250
  checkpoint_every_steps: 250
validation:
  thresholds: [0.001, 0.002, 0.005, 0.01, 0.02, 0.05]
  batch_size: 8
