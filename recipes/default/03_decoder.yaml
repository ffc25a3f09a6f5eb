# Stage 3: a cheaper decoder (preset shuffle2_lite). The decoder's full-resolution stage (upsample +
# two 3x3 convs at 256x512) is linear, so it folds exactly into a 3x3 conv to 4 channels at 128x256 +
# PixelShuffle(2); one of the two 128x256 blocks is dropped. Started from stage 2's decoder folded into
# that form and distilled against it (L1) on the frozen encoder's lidar latents and stage 2's 1-step
# latents of every 16th training frame.
#   radarsfd train-decoder --config recipes/default/03_decoder.yaml [--resume]        # -> runs/decoder_cpu_lite/best
#   radarsfd train-decoder --config recipes/default/03_decoder.yaml --assemble runs/radarsfd-cpu-s-fastdec
run_dir: runs/decoder_cpu_lite
seed: 0
data:
  source: radarhd
  every: 16           # 1,200 training frames (2,400 latents), computed once
  val_every: 10
  max_val_frames: 200 # the 200 validation frames benchmarks/validate_checkpoint.py scores
  lidar_target: binary
teacher:
  path: runs/cpu_default/best    # stage 2's pipeline: its decoder is distilled, vae + U-Net stay frozen
decoder_latents:
  dir: cache/decoder_latents
  batch_size: 8
model:
  preset: shuffle2_lite
  init: fold
training:
  batch_size: 4         # pairs a step: 8 latent crops (lidar + predicted), teacher and student on each
  lr: 3.0e-4
  warmup_steps: 100
  max_steps: 1500
  max_minutes: 30
  latent_crop: [16, 32]   # -> 128x256 pixels through teacher and student
  lidar_latent_weight: 1.0
  predicted_latent_weight: 1.0
  ema_decay: 0.0
  autocast: none
  threads: 1
  log_every: 20
  val_every_steps: 250
  checkpoint_every_steps: 250
validation:
  thresholds: [0.001, 0.002, 0.005, 0.01, 0.02, 0.05]
  batch_size: 8
