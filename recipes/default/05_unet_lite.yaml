# Stage 5: a smaller U-Net (preset cpu_lite: 16, 32, 64, 128 channels, 2.1 M parameters against 3.75 M;
# half the width at the two finest levels, where the CPU spends most of the U-Net's time), random init,
# distilled against the frozen U-Net's x0 prediction on every 4th training frame and its mirror (the
# teacher runs in the loop): half of each batch at the single step (x_T = 0, t = T), half at the
# trailing 1 / 2 / 4-step timesteps, so multi-step sampling and the K-sample ensemble keep working.
#   radarsfd distill-unet --config recipes/default/05_unet_lite.yaml [--resume]   # -> runs/unet_distill_cpu_lite/best
#   radarsfd distill-unet --config recipes/default/05_unet_lite.yaml --assemble runs/radarsfd-cpu-lite
run_dir: runs/unet_distill_cpu_lite
seed: 0
data:
  source: radarhd
  every: 4
  mirror: true
  val_every: 10
  max_val_frames: 200
  lidar_target: binary
teacher:
  path: runs/radarsfd-cpu-s-fastenc   # stage 4's model: its U-Net is distilled, the rest stays frozen
model:
  preset: cpu_lite
training:
  batch_size: 16
  lr: 1.5e-4            # the shipped run used 5e-4 for steps 1-2,525, then resumed at 1.5e-4
  warmup_steps: 100
  max_steps: 4000
  max_minutes: 80
  one_step_fraction: 0.5
  noisy_timesteps: [999, 749, 499, 249]
  ema_decay: 0.995
  autocast: none
  threads: 1
  log_every: 20
  val_every_steps: 250
  checkpoint_every_steps: 250
validation:
  thresholds: [0.001, 0.002, 0.005, 0.01, 0.02]   # the teacher's threshold is 0.001
  batch_size: 8
