# Second CPU model: continues radarsfd-cpu-s on every training frame plus its left-right mirror, with
# the noisy half of each batch at the timesteps the trailing 1/2/4-step samplers and the K-sample
# ensemble visit (999, 749, 499, 249) instead of t ~ U{0..999}.
#   radarsfd train --config config/train_cpu_v2.yaml [--resume]     # -> runs/cpu_v2/best
base: train_cpu_default.yaml
run_dir: runs/cpu_v2
data:
  every: 1
  mirror: true
latent_cache:
  enabled: false       # 38 k pairs would take ~5 h to cache on one fp32 core; on-the-fly encoding sees fresh pairs at once
autoencoder:
  path: models/radarsfd-cpu-s/vae      # the frozen AE of the shipped model (its latents)
model:
  unet:
    init: pretrained
    pretrained_path: models/radarsfd-cpu-s/unet
training:
  lr: 5.0e-5            # 1.5e-4 for steps 1-693 (validation got worse than the start); lowered on resume at 693
  warmup_steps: 100
  noisy_timesteps: [999, 749, 499, 249]
  autocast: none          # fp32: correct everywhere, and faster than emulated bf16 on CPUs without AMX
  threads: 1
  val_every_steps: 500
  checkpoint_every_steps: 250
validation:
  thresholds: [0.002, 0.005, 0.01, 0.02, 0.05, 0.1]
