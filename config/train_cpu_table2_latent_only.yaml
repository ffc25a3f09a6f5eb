# Table II on the CPU preset, loss row: latent MSE only, no pixel loss through the frozen decoder.
base: train_cpu_table2_concat.yaml
run_dir: runs/table2_latent_only
pixel_loss:
  weight: 0.0
