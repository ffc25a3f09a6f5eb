# Section 37's distance term at a quarter of its weight (docs/training.md section 37, second run):
# at 4 the decoder drew almost nothing within 500 steps. With the occupied weight 2, the per-pixel
# optimum of the two terms is y = (4 p - w_d E[d] / 0.5 m) / (2 (1 + p)) for a lidar probability p,
# so at 4 a pixel is dropped unless p is above about 0.17, and at 1 above about 0.05.
#   radarsfd train-decoder --config config/train_decoder_adapted_distance1_every_d2x4.yaml [--resume]
#   radarsfd train-decoder --config config/train_decoder_adapted_distance1_every_d2x4.yaml --assemble runs/cand37_B1
base: train_decoder_adapted_distance_every_d2x4.yaml
run_dir: runs/decoder_adapted_distance1_every_d2x4
training:
  predicted_distance_weight: 1.0
