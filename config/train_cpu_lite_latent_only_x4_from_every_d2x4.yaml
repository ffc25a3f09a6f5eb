# Section 13's recipe (the latent-only loss, every 4th training frame plus its left-right mirror) on
# the default's U-Net (radarsfd-cpu-fast-every-d2x4), to be blended with it at the fixed alpha = 0.5
# as radarsfd-cpu-fast-wise was made from radarsfd-cpu-fast (docs/training.md sections 14 and 23).
# Checkpoints are kept by validation CD + MHD over the thresholds the default's near-binary masks need.
# Outcome (section 23): the blend won on validation and lost on the test split; it is not shipped.
#   radarsfd train --config config/train_cpu_lite_latent_only_x4_from_every_d2x4.yaml --build-cache-only   # resumable
#   radarsfd train --config config/train_cpu_lite_latent_only_x4_from_every_d2x4.yaml [--resume]           # -> runs/lite_latent_only_x4_D/best
#   radarsfd train --config config/train_cpu_lite_latent_only_x4_from_every_d2x4.yaml --assemble runs/D_x4 \
#       --parts-from models/radarsfd-cpu-fast-every-d2x4
#   radarsfd interpolate-unet models/radarsfd-cpu-fast-every-d2x4 runs/D_x4 --alpha 0.5 --out runs/cand23_F
base: train_cpu_lite_latent_only_x4.yaml
run_dir: runs/lite_latent_only_x4_D
model:
  unet:
    pretrained_path: models/radarsfd-cpu-fast-every-d2x4/unet
training:
  max_minutes: 45
validation:
  thresholds: [0.0005, 0.005, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5]
  criterion: cd+mhd
