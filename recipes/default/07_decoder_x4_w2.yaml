# Stage 7: stage 6's best student continued with the occupied pixels weighted 2 (at 5 it still
# over-fills a little), lower lr, longer. A new weight or lr starts a new run (init pretrained)
# rather than a --resume.
#   radarsfd train-decoder --config recipes/default/07_decoder_x4_w2.yaml   # -> runs/decoder_cpu_x4_weighted2/final
base: 06_decoder_x4.yaml
run_dir: runs/decoder_cpu_x4_weighted2
model:
  init: pretrained
  pretrained_path: runs/decoder_cpu_x4_weighted5/best   # stage 6
training:
  occupied_weight: 2.0
  lr: 3.0e-4
  warmup_steps: 50
  max_steps: 12000
  max_minutes: 60
