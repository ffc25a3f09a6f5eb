# The weight-2 shuffle4 run continued from where it stopped (runs/decoder_cpu_x4_weighted2/final),
# lr lowered, and the kept student chosen by CD + MHD: from step 1,000 on that run was at or below the
# teacher on both means, but its best by CD alone (step 500) gave 0.009 m of MHD away.
#   radarsfd train-decoder --config config/train_decoder_cpu_x4_weighted2b.yaml [--resume]
#   radarsfd train-decoder --config config/train_decoder_cpu_x4_weighted2b.yaml --assemble models/radarsfd-cpu-fast \
#       --parts-from models/radarsfd-cpu-lite
base: train_decoder_cpu_x4_weighted2.yaml
run_dir: runs/decoder_cpu_x4_weighted2b
model:
  pretrained_path: runs/decoder_cpu_x4_weighted2/final
training:
  lr: 1.0e-4
  warmup_steps: 20
  max_minutes: 15
validation:
  criterion: cd+mhd
