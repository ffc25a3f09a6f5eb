# Distil the shipped model's K = 4 ensemble into its single step: the student (initialised from
# radarsfd-cpu-s) learns, on every 16th training frame, the mask the K = 4 ensemble publishes at its
# validated threshold; validation stays on the real lidar of the validation trajectories.
#   radarsfd calibrate-threshold --model models/radarsfd-cpu-s --samples 4 --write     # K = 4's threshold
#   radarsfd distill-targets --teacher models/radarsfd-cpu-s --samples 4 \
#       --config config/train_cpu_distill_k4.yaml --out cache/teacher_k4
#   radarsfd train --config config/train_cpu_distill_k4.yaml [--resume]        # -> runs/cpu_distill_k4/best
base: train_cpu_default.yaml
run_dir: runs/cpu_distill_k4
data:
  every: 16
  teacher_targets: cache/teacher_k4
autoencoder:
  path: models/radarsfd-cpu-s/vae      # the teacher's frozen AE: the student decodes through the same latent
model:
  unet:
    init: pretrained
    pretrained_path: models/radarsfd-cpu-s/unet
training:
  lr: 1.0e-4
  warmup_steps: 50
  max_steps: 1200
  one_step_fraction: 0.75   # most of each batch at the single-step input the distillation is for
  autocast: none            # fp32: faster than emulated bf16 on CPUs without AMX / AVX512_BF16
  threads: 1
  val_every_steps: 300
  checkpoint_every_steps: 150
validation:
  thresholds: [0.002, 0.005, 0.01, 0.02, 0.05, 0.1]
