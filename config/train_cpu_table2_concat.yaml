# Table II on the CPU preset (docs/training.md section 10), reference row: the shipped recipe (latent
# concatenation, latent MSE + pixel loss, resize_latent alignment) trained from scratch at a short,
# equal budget for every row: 1,200 steps on every 16th training frame (the latent cache of
# train_cpu_sim_control.yaml), seed 0, float32, one thread. Rows differ from this file in one setting.
#   radarsfd train --config config/train_cpu_table2_concat.yaml [--resume]   # -> runs/table2_concat/best
base: train_cpu_default.yaml
run_dir: runs/table2_concat
data:
  every: 16
autoencoder:
  path: models/radarsfd-cpu-s/vae      # the shipped model's frozen AE
training:
  max_steps: 1200
  autocast: none            # fp32: faster than emulated bf16 on CPUs without AMX / AVX512_BF16
  threads: 1
  val_every_steps: 600
  checkpoint_every_steps: 200
validation:
  thresholds: [0.002, 0.005, 0.01, 0.02, 0.05, 0.1]
