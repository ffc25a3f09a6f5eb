# Ablation (RadarSFD Table II): no Marigold prior, the same U-Net from random init.
base: paper.yaml
run_dir: runs/ablation_random_init
model:
  unet:
    init: random
training:
  lr: 1.0e-4
