# Section 18's distillation with one change, the teacher: C, the alpha 0.5 blend of the every-frame
# run's best U-Net with radarsfd-cpu-fast (docs/training.md section 20), at 2 steps x K = 4 and its
# own validated 2 x 4 threshold. The student starts from C's U-Net and learns, on every 4th training
# frame, the mask C's 2 x 4 setting publishes; validation stays on the real lidar of the validation
# trajectories (docs/training.md section 21).
#   radarsfd interpolate-unet models/radarsfd-cpu-fast runs/lite_latent_only_every/best --alpha 0.5 --out runs/cand20_C_s20000
#   radarsfd calibrate-threshold --model runs/cand20_C_s20000 --every 10 --steps 2 --samples 4 --criterion cd+mhd --write ...
#   radarsfd distill-targets --teacher runs/cand20_C_s20000 --steps 2 --samples 4 \
#       --config config/train_cpu_lite_distill_C_2x4.yaml --out cache/teacher_C_2x4
#   radarsfd train --config config/train_cpu_lite_distill_C_2x4.yaml [--resume]     # -> runs/lite_distill_C_2x4/best
#   radarsfd train --config config/train_cpu_lite_distill_C_2x4.yaml --assemble runs/NEW --parts-from runs/cand20_C_s20000
# The result ships as models/radarsfd-cpu-fast-every-d2x4, the default.
base: train_cpu_lite_distill_2x4.yaml
run_dir: runs/lite_distill_C_2x4
data:
  teacher_targets: cache/teacher_C_2x4
model:
  unet:
    pretrained_path: runs/cand20_C_s20000/unet
