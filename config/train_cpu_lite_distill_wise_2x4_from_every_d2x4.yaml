# Section 18's distillation with two changes (docs/training.md section 24): the student starts from
# the default's U-Net (radarsfd-cpu-fast-every-d2x4, D) rather than the teacher's, and the teacher,
# radarsfd-cpu-fast-wise at 2 steps x K = 4 and its validated threshold 0.225, is the best sampling
# setting on the validation split of the models this repository ships (0.1754 / 0.1123 against D's
# single step 0.1785 / 0.1164). Every 4th training frame, no mirror; validation on the real lidar.
#   radarsfd distill-targets --teacher models/radarsfd-cpu-fast-wise --steps 2 --samples 4 \
#       --config config/train_cpu_lite_distill_wise_2x4_from_every_d2x4.yaml --out cache/teacher_wise_2x4
#   radarsfd train --config config/train_cpu_lite_distill_wise_2x4_from_every_d2x4.yaml --build-cache-only
#   radarsfd train --config config/train_cpu_lite_distill_wise_2x4_from_every_d2x4.yaml [--resume]   # -> runs/lite_distill_wise_to_D/best
#   radarsfd train --config config/train_cpu_lite_distill_wise_2x4_from_every_d2x4.yaml --assemble runs/cand24_G \
#       --parts-from models/radarsfd-cpu-fast-every-d2x4
# Outcome (section 24): kept step 6,500 calibrated to 0.1748 / 0.1185, MHD above the default's 0.1164, so
# the gate failed and the test split was not touched; the student is not shipped.
base: train_cpu_lite_distill_2x4.yaml
run_dir: runs/lite_distill_wise_to_D
model:
  unet:
    pretrained_path: models/radarsfd-cpu-fast-every-d2x4/unet
validation:
  thresholds: [0.005, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5]
  criterion: cd+mhd
