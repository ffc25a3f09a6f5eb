# Ablation (RadarSFD Table II): latent MSE only (no L1 / SSIM / LPIPS on the decoded x0).
base: paper.yaml
run_dir: runs/ablation_no_pixel_loss
pixel_loss:
  weight: 0.0
  lpips: 0.0
