# The pixel loss for the last part of training (docs/training.md section 15): the x4 latent-only run's
# kept U-Net (config/train_cpu_lite_latent_only_x4.yaml, step 12,000) continued on the same pairs (every
# 4th training frame plus its mirror, the same latent cache) with the shipped recipe's pixel loss back on
# (L1 with occupied pixels x5, SSIM 0.2, Dice 0.5 through the frozen decoder on a 16 x 32 latent crop),
# a lower learning rate, the kept U-Net chosen by validation CD + MHD. Its U-Net is then interpolated
# with radarsfd-cpu-fast's as radarsfd-cpu-fast-wise was (alpha 0.5).
#   radarsfd train --config config/train_cpu_lite_x4_pixel_late.yaml [--resume]   # -> runs/lite_x4_pixel_late/best
#   radarsfd train --config config/train_cpu_lite_x4_pixel_late.yaml --assemble runs/NEW --parts-from models/radarsfd-cpu-fast
base: train_cpu_lite_latent_only_x4.yaml
run_dir: runs/lite_x4_pixel_late
model:
  unet:
    pretrained_path: runs/lite_latent_only_x4/best/unet
pixel_loss:
  weight: 1.0
training:
  lr: 1.0e-4
  warmup_steps: 50
  max_minutes: 75
  val_every_steps: 500
validation:
  thresholds: [0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2]
  criterion: cd+mhd
