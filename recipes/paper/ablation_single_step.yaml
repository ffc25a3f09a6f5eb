# Ablation: Garcia et al. 2024 end-to-end single step (t = T, x_T = 0, x0 in one evaluation).
base: paper.yaml
run_dir: runs/ablation_single_step
training:
  one_step_fraction: 1.0
inference:
  num_inference_steps: 1
  init_noise: zero
