# Stage 10, the default: the blend C's 2 DDIM steps x K = 4 distilled into its single step. The student
# starts from C's U-Net and learns, on every 4th training frame (4,779 pairs, no mirror), the mask C's
# 2 x 4 setting publishes at its calibrated threshold; latent MSE only, 3/4 of each batch at the
# single-step input, kept by validation CD + MHD on the real lidar of the validation trajectories.
#   radarsfd distill-targets --teacher runs/cand20_C_s20000 --steps 2 --samples 4 \
#       --config recipes/default/10_distill_2x4.yaml --out cache/teacher_C_2x4
#   radarsfd train --config recipes/default/10_distill_2x4.yaml --build-cache-only
#   radarsfd train --config recipes/default/10_distill_2x4.yaml                  # -> runs/lite_distill_C_2x4/best
#   radarsfd train --config recipes/default/10_distill_2x4.yaml --assemble models/radarsfd-cpu-fast-every-d2x4 \
#       --parts-from runs/cand20_C_s20000
# then calibrated (docs/training.md, "Calibration").
base: 09_unet_every.yaml
run_dir: runs/lite_distill_C_2x4
data:
  every: 4
  mirror: false
  teacher_targets: cache/teacher_C_2x4
model:
  unet:
    pretrained_path: runs/cand20_C_s20000/unet   # the blend C
training:
  lr: 1.0e-4
  warmup_steps: 50
  max_minutes: 40
  one_step_fraction: 0.75   # most of each batch at the single-step input the distillation is for
validation:
  thresholds: [0.005, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5]
  criterion: cd+mhd
