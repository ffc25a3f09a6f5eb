# The x4 latent-only U-Net (cpu_small, docs/training.md sections 12-13) distilled into the default's
# cpu_lite U-Net, so the better teacher ships inside the compiled backend's speed budget. Teacher =
# runs/latent_only_x4's best (step 8,056, validation 0.157 / 0.134) with radarsfd-cpu-fast's parts:
#   radarsfd train --config config/train_cpu_latent_only_x4.yaml --assemble runs/x4_teacher_8056 \
#       --parts-from models/radarsfd-cpu-fast
# The student starts from a 500-step distillation of the same U-Net at step 7,006 (run
# runs/unet_distill_cpu_lite_x4_t7006, itself started from radarsfd-cpu-fast's U-Net), not at random.
#   radarsfd distill-unet --config config/distill_unet_cpu_lite_x4.yaml [--resume]   # -> runs/unet_distill_cpu_lite_x4/best
#   radarsfd distill-unet --config config/distill_unet_cpu_lite_x4.yaml --assemble models/NEW
base: distill_unet_cpu_lite.yaml
run_dir: runs/unet_distill_cpu_lite_x4
teacher:
  path: runs/x4_teacher_8056
model:
  preset: cpu_lite
  init: pretrained
  pretrained_path: runs/unet_distill_cpu_lite_x4_t7006/best
training:
  lr: 3.0e-4
  warmup_steps: 50
  max_steps: 6000
  max_minutes: 120
  val_every_steps: 250
  threads: 2
validation:
  thresholds: [0.0005, 0.001, 0.002, 0.005, 0.01, 0.02]
  criterion: cd
