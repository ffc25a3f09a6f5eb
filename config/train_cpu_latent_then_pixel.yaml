# Table II, loss row continued (docs/training.md section 10): the latent-only run's U-Net at step 2,400
# (runs/table2_latent_only/best copied to runs/table2_latent_only_step2400) fine-tuned with the
# shipped recipe's pixel loss added, on the same frames, lr 1e-4. Compared at equal wall time
# with the latent-only run continuing: does the pixel loss pay once the latent is learned?
#   radarsfd train --config config/train_cpu_latent_then_pixel.yaml [--resume]   # -> runs/latent_then_pixel/best
base: train_cpu_table2_concat.yaml
run_dir: runs/latent_then_pixel
model:
  unet:
    init: pretrained
    pretrained_path: runs/table2_latent_only_step2400/unet
training:
  lr: 1.0e-4
  warmup_steps: 50
  max_steps: 3000
  val_every_steps: 300
  checkpoint_every_steps: 150
