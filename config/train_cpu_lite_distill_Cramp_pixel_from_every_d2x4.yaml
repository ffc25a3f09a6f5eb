# Section 30's distillation with the pixel loss added (docs/training.md section 33): the student starts
# from the default's U-Net (radarsfd-cpu-fast-every-d2x4, D) and learns C's 2 steps x K = 4 masks
# (cache/teacher_Cramp_2x4, section 30) with the latent MSE plus the shipped recipe's pixel loss through
# the frozen decoder against the same mask (L1 with occupied pixels x5, SSIM 0.2, Dice 0.5, on a 16 x 32
# latent crop). The latent cache is section 30's (same pairs, same teacher digest).
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_pixel_from_every_d2x4.yaml [--resume]   # -> runs/lite_distill_Cramp_pixel_to_D/best
#   radarsfd train --config config/train_cpu_lite_distill_Cramp_pixel_from_every_d2x4.yaml --assemble runs/cand33_P \
#       --parts-from models/radarsfd-cpu-fast-every-d2x4
base: train_cpu_lite_distill_Cramp_2x4_from_every_d2x4.yaml
run_dir: runs/lite_distill_Cramp_pixel_to_D
pixel_loss:
  weight: 1.0   # back on; its terms are train_cpu_default.yaml's (the base chain only zeroes the weight)
training:
  max_minutes: 40
