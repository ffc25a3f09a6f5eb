# The regression control of the x4 fine-tune (docs/training.md section 16): config/train_cpu_lite_latent_only_x4.yaml
# with the whole batch at the single-step input (t = T from a zero latent, one_step_fraction 1.0: the
# regressor's objective) instead of half the batch at random timesteps, from the same start
# (radarsfd-cpu-fast's U-Net), on the same pairs, seed and learning rate, for the 12,000 steps at which
# the diffusion run's kept U-Net was taken; the kept U-Net chosen by the same validation CD. Its U-Net is
# interpolated with radarsfd-cpu-fast's at alpha 0.5, as radarsfd-cpu-fast-wise's was, so the two
# blends differ only in the fine-tune's objective.
#   radarsfd train --config config/train_cpu_lite_x4_regression.yaml [--resume]   # -> runs/lite_x4_regression/best
base: train_cpu_lite_latent_only_x4.yaml
run_dir: runs/lite_x4_regression
training:
  one_step_fraction: 1.0
  max_steps: 12000
  max_minutes: 70
