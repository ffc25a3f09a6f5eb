# shuffle4 (no 128x256 level, no full-resolution stage; 8.4 ms against 22 ms for the shipped decoder)
# with the teacher's occupied pixels weighted in the distillation L1: the plain-L1 run
# (train_decoder_cpu_x4.yaml) collapsed to an empty BEV within 250 steps.
#   radarsfd train-decoder --config config/train_decoder_cpu_x4_weighted.yaml [--resume]   # -> runs/decoder_cpu_x4_weighted/best
base: train_decoder_cpu_x4.yaml
run_dir: runs/decoder_cpu_x4_weighted
training:
  occupied_weight: 20.0    # ~2-5 % of the teacher's pixels are above occupied_level: about half the weight
  occupied_level: 0.05
  max_minutes: 25
