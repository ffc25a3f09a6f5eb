# The latent-only recipe on four times the data (every 4th training frame plus its left-right mirror,
# docs/training.md section 12) trained directly on the default's cpu_lite U-Net, continued from the
# shipped radarsfd-cpu-fast U-Net. Section 12 trained the cpu_small U-Net this way and distilled it
# into cpu_lite; this runs the same recipe on the shipped architecture in one stage, so no teacher or
# run directory from an earlier session is needed. Two threads (nothing else runs beside it).
#   radarsfd train --config config/train_cpu_lite_latent_only_x4.yaml --build-cache-only   # the latents, resumable
#   radarsfd train --config config/train_cpu_lite_latent_only_x4.yaml [--resume]           # -> runs/lite_latent_only_x4/best
#   radarsfd train --config config/train_cpu_lite_latent_only_x4.yaml --assemble models/NEW --parts-from models/radarsfd-cpu-fast
base: train_cpu_table2_latent_only.yaml
run_dir: runs/lite_latent_only_x4
data:
  every: 4
  mirror: true
model:
  unet:
    preset: cpu_lite
    init: pretrained
    pretrained_path: models/radarsfd-cpu-fast/unet
training:
  max_steps: 200000
  max_minutes: 110
  warmup_steps: 100
  val_every_steps: 500
  checkpoint_every_steps: 250
  threads: 2
validation:
  thresholds: [0.0005, 0.001, 0.002, 0.005, 0.01, 0.02]
  criterion: cd
