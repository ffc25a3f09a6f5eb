# Ablation: pixel loss L1 only (no SSIM, no LPIPS).
base: paper.yaml
run_dir: runs/ablation_l1_only
pixel_loss:
  ssim: 0.0
  lpips: 0.0
