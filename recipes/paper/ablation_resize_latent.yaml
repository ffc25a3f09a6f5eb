# Ablation: radar/lidar alignment by resizing the radar *latent* (4x32x8 -> 4x32x64) instead of the BEV.
base: paper.yaml
run_dir: runs/ablation_resize_latent
model:
  alignment: resize_latent
