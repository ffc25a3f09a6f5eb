# Section 18's distillation with one change: the student learns the teacher's soft mean BEV (the K = 4
# mean of radarsfd-cpu-fast-wise's 2-step outputs, before its threshold) instead of the mask it
# publishes, so the single step keeps the teacher's graded certainty (docs/training.md section 19).
#   radarsfd distill-targets --teacher models/radarsfd-cpu-fast-wise --steps 2 --samples 4 --target mean_bev \
#       --config config/train_cpu_lite_distill_2x4_soft.yaml --out cache/teacher_wise_2x4_mean
#   radarsfd train --config config/train_cpu_lite_distill_2x4_soft.yaml [--resume]   # -> runs/lite_distill_2x4_soft/best
#   radarsfd train --config config/train_cpu_lite_distill_2x4_soft.yaml --assemble models/NEW --parts-from models/radarsfd-cpu-fast-wise
base: train_cpu_lite_distill_2x4.yaml
run_dir: runs/lite_distill_2x4_soft
data:
  teacher_targets: cache/teacher_wise_2x4_mean
  lidar_target: intensity   # pixel / 255: the soft target as written (binary would make every faint pixel a point)
