# The control for the latent-only run (train_cpu_table2_latent_only.yaml): the same U-Net, data, loss,
# seed and steps, but a plain regressor (one forward pass at t = T from a zero latent, no noise), so
# the two runs' validation rows at equal steps say what diffusion training buys in this recipe.
#   radarsfd train --config config/train_cpu_table2_latent_only_regressor.yaml [--resume]
base: train_cpu_table2_latent_only.yaml
run_dir: runs/table2_latent_only_regressor
model:
  mode: regressor
training:
  max_steps: 6000
