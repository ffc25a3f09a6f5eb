# Distil radarsfd-cpu-fast-wise's best sampling setting (2 steps x K = 4 at its validated threshold 0.225,
# docs/training.md section 17) into its single step: the student starts from radarsfd-cpu-fast-wise's
# U-Net and learns, on every 4th training frame, the mask the 2 x 4 setting publishes; validation
# stays on the real lidar of the validation trajectories (docs/training.md section 18).
#   radarsfd distill-targets --teacher models/radarsfd-cpu-fast-wise --steps 2 --samples 4 \
#       --config config/train_cpu_lite_distill_2x4.yaml --out cache/teacher_wise_2x4
#   radarsfd train --config config/train_cpu_lite_distill_2x4.yaml [--resume]     # -> runs/lite_distill_2x4/best
#   radarsfd train --config config/train_cpu_lite_distill_2x4.yaml --assemble models/NEW --parts-from models/radarsfd-cpu-fast-wise
# The result ships as models/radarsfd-cpu-fast-d2x4 (the default until section 21's radarsfd-cpu-fast-every-d2x4).
base: train_cpu_table2_latent_only.yaml
run_dir: runs/lite_distill_2x4
data:
  every: 4
  mirror: false
  teacher_targets: cache/teacher_wise_2x4
model:
  unet:
    preset: cpu_lite
    init: pretrained
    pretrained_path: models/radarsfd-cpu-fast-wise/unet
training:
  lr: 1.0e-4
  warmup_steps: 50
  max_steps: 200000
  max_minutes: 40
  one_step_fraction: 0.75   # most of each batch at the single-step input the distillation is for
  val_every_steps: 500
  checkpoint_every_steps: 250
  threads: 2
validation:
  thresholds: [0.005, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5]
  criterion: cd+mhd
