# Section 30's distillation on every training frame rather than every 4th (docs/training.md section 35):
# the student starts from the default's U-Net (radarsfd-cpu-fast-every-d2x4, D) and learns, with the
# latent MSE alone, the mask C publishes at 2 steps x K = 4 with its ramp, on all the training
# trajectories' frames (no mirror: the teacher labels the frames it is given). C is section 30's
# teacher rebuilt and kept in the repository (teachers/radarsfd-cpu-fast-every-C, section 38); the
# latent cache is encoded on ONNX Runtime (about 30 minutes for the 19,085 pairs on two cores).
#   radarsfd distill-targets --teacher teachers/radarsfd-cpu-fast-every-C --steps 2 --samples 4 \
#       --config config/train_cpu_lite_distill_Cramp_every_from_every_d2x4.yaml --out cache/teacher_Cramp_2x4_every   # resumes
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_every_from_every_d2x4.yaml --build-cache-only   # resumes; no time budget unless --max-minutes
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_every_from_every_d2x4.yaml [--resume]   # -> runs/lite_distill_Cramp_every_to_D/best
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_every_from_every_d2x4.yaml --assemble runs/cand35_E \
#       --parts-from models/radarsfd-cpu-fast-every-d2x4
base: train_cpu_lite_distill_Cramp_2x4_from_every_d2x4.yaml
run_dir: runs/lite_distill_Cramp_every_to_D
data:
  every: 1
  teacher_targets: cache/teacher_Cramp_2x4_every
training:
  max_minutes: 40
latent_cache:
  encoder: onnxruntime
