# The latent-only recipe (Table II, docs/training.md section 10) on four times the data: every 4th
# training frame plus its left-right mirror (~10,600 pairs against 1,204), continuing the 4,800-step
# latent-only U-Net (runs/table2_latent_only/best). Section 11 found that run ahead on validation
# but not on the test split's other recordings; the shipped default saw every 4th frame.
#   radarsfd train --config config/train_cpu_latent_only_x4.yaml --build-cache-only   # the latents, resumable
#   radarsfd train --config config/train_cpu_latent_only_x4.yaml [--resume]           # -> runs/latent_only_x4/best
base: train_cpu_table2_latent_only.yaml
run_dir: runs/latent_only_x4
data:
  every: 4
  mirror: true
model:
  unet:
    init: pretrained
    pretrained_path: runs/table2_latent_only/best/unet
training:
  max_steps: 200000
  warmup_steps: 100
  val_every_steps: 1000
  checkpoint_every_steps: 250
