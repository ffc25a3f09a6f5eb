# Ablation: SD2 prior instead of Marigold (conv_in widened 4 -> 8 by Marigold's repeat-and-halve rule).
base: paper.yaml
run_dir: runs/ablation_sd2_init
model:
  unet:
    preset: sd2
    pretrained_path: models/stable-diffusion-2/unet
