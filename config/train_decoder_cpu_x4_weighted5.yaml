# train_decoder_cpu_x4_weighted.yaml with the occupied pixels weighted 5 instead of 20 (at 20 the
# student over-fills: validation CD below the teacher's, MHD 0.02-0.03 m above it).
#   radarsfd train-decoder --config config/train_decoder_cpu_x4_weighted5.yaml [--resume]   # -> runs/decoder_cpu_x4_weighted5/best
base: train_decoder_cpu_x4_weighted.yaml
run_dir: runs/decoder_cpu_x4_weighted5
training:
  occupied_weight: 5.0
  max_minutes: 10
