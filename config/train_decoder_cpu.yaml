# A cheaper decoder for radarsfd-cpu-s: the decoder's full-resolution stage (upsample + two 3x3 convs
# at 256x512) as a 3x3 conv to 4 channels at 128x256 + PixelShuffle(2), started from the shipped
# decoder folded into that form (exact but for the outer pixel ring) and distilled against it on
# the frozen encoder's lidar latents and the shipped U-Net's 1-step latents of training frames.
#   radarsfd train-decoder --config config/train_decoder_cpu.yaml [--resume]   # -> runs/decoder_cpu/best
#   radarsfd train-decoder --config config/train_decoder_cpu.yaml --assemble models/radarsfd-cpu-s-fastdec
run_dir: runs/decoder_cpu
seed: 0
data:
  source: radarhd
  every: 16           # 1,200 training frames (2,400 latents); the latents are computed once (~0.5 s a frame)
  val_every: 10
  max_val_frames: 200 # the 200 validation frames benchmarks/validate_checkpoint.py scores
  lidar_target: binary
teacher:
  path: models/radarsfd-cpu-s
decoder_latents:
  dir: cache/decoder_latents
  batch_size: 8
model:
  preset: shuffle2
  init: fold
training:
  batch_size: 4         # pairs a step: 8 latent crops (lidar + predicted), teacher and student on each
  lr: 1.0e-4
  warmup_steps: 50
  max_steps: 400
  max_minutes: 30
  latent_crop: [16, 32]   # -> 128x256 pixels through teacher and student
  lidar_latent_weight: 1.0
  predicted_latent_weight: 1.0
  ema_decay: 0.0
  autocast: none
  threads: 1
  log_every: 20
  val_every_steps: 100
  checkpoint_every_steps: 100
validation:
  thresholds: [0.001, 0.002, 0.005, 0.01, 0.02, 0.05]   # the shipped sweep chose 0.002, its lowest
  batch_size: 8
