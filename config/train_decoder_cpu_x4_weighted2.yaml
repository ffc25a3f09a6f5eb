# shuffle4 continued from the weight-5 run's best student (runs/decoder_cpu_x4_weighted5/best, step
# 1,750) with the occupied pixels weighted 2: at 5 the student still over-fills a little (validation
# MHD 0.006 m above the teacher's), and plain L1 from a random head collapsed. Lower lr, longer.
#   radarsfd train-decoder --config config/train_decoder_cpu_x4_weighted2.yaml [--resume]   # -> runs/decoder_cpu_x4_weighted2/best
base: train_decoder_cpu_x4_weighted.yaml
run_dir: runs/decoder_cpu_x4_weighted2
model:
  init: pretrained
  pretrained_path: runs/decoder_cpu_x4_weighted5/best
training:
  occupied_weight: 2.0
  lr: 3.0e-4
  warmup_steps: 50
  max_steps: 12000
  max_minutes: 60
