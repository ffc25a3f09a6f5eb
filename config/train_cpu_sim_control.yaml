# Control for the simulated-pairs experiment (docs/training.md section 9): radarsfd-cpu-s fine-tuned on
# every 16th real training frame only, with the same steps, learning rate and seed as
# train_cpu_sim_mix.yaml, so any difference between the two comes from the simulated pairs.
#   radarsfd train --config config/train_cpu_sim_control.yaml [--resume]   # -> runs/cpu_sim_control/best
base: train_cpu_default.yaml
run_dir: runs/cpu_sim_control
data:
  every: 16
autoencoder:
  path: models/radarsfd-cpu-s/vae      # the shipped model's frozen AE (its latents)
model:
  unet:
    init: pretrained
    pretrained_path: models/radarsfd-cpu-s/unet
training:
  lr: 1.0e-4
  warmup_steps: 50
  max_steps: 900
  autocast: none            # fp32: faster than emulated bf16 on CPUs without AMX / AVX512_BF16
  threads: 1
  val_every_steps: 300
  checkpoint_every_steps: 150
validation:
  thresholds: [0.002, 0.005, 0.01, 0.02, 0.05, 0.1]
