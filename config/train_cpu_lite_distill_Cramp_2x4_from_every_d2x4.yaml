# Section 24's distillation with section 20's teacher rebuilt (docs/training.md section 29): the
# student starts from the default's U-Net (radarsfd-cpu-fast-every-d2x4, D) and learns, on every 4th
# training frame, the mask that C (the alpha 0.5 blend of the every-frame run's step-20,000 U-Net with
# radarsfd-cpu-fast) publishes at 2 steps x K = 4 with its own validated threshold ramp.
#   radarsfd train --config config/train_cpu_lite_latent_only_every.yaml --max-steps 20000        # -> runs/lite_latent_only_every/best
#   radarsfd interpolate-unet models/radarsfd-cpu-fast runs/lite_latent_only_every/best --alpha 0.5 --out runs/cand29_C
#   radarsfd calibrate-threshold --model runs/cand29_C --every 10 --steps 2 --samples 4 --far-thresholds ... --criterion cd+mhd --write
#   radarsfd distill-targets --teacher runs/cand29_C --steps 2 --samples 4 \
#       --config config/train_cpu_lite_distill_Cramp_2x4_from_every_d2x4.yaml --out cache/teacher_Cramp_2x4
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_2x4_from_every_d2x4.yaml --build-cache-only
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_2x4_from_every_d2x4.yaml [--resume]   # -> runs/lite_distill_Cramp_to_D/best
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_2x4_from_every_d2x4.yaml --assemble runs/cand29_S \
#       --parts-from models/radarsfd-cpu-fast-every-d2x4
base: train_cpu_lite_distill_wise_2x4_from_every_d2x4.yaml
run_dir: runs/lite_distill_Cramp_to_D
data:
  teacher_targets: cache/teacher_Cramp_2x4
training:
  max_minutes: 35
