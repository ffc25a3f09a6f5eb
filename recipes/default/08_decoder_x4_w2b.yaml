# Stage 8: stage 7 continued from where it stopped, lr lowered, the kept student chosen by CD + MHD
# (by CD alone stage 7 kept an early checkpoint that gave 9 mm of MHD away). Assembled into stage 5's
# model, it makes radarsfd-cpu-fast: every part of the default but its U-Net.
#   radarsfd train-decoder --config recipes/default/08_decoder_x4_w2b.yaml   # -> runs/decoder_cpu_x4_weighted2b/best
#   radarsfd train-decoder --config recipes/default/08_decoder_x4_w2b.yaml --assemble runs/radarsfd-cpu-fast \
#       --parts-from runs/radarsfd-cpu-lite
base: 07_decoder_x4_w2.yaml
run_dir: runs/decoder_cpu_x4_weighted2b
model:
  pretrained_path: runs/decoder_cpu_x4_weighted2/final   # stage 7's last weights
training:
  lr: 1.0e-4
  warmup_steps: 20
  max_minutes: 15
validation:
  criterion: cd+mhd
