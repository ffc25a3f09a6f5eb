# Section 36's adapted decoder with the distance term (docs/training.md section 37): what the decoder
# draws from the single step's latent is also charged by its distance to the lidar (the protocol's
# distance of each pixel to the nearest lidar point, clipped at 0.5 m). Its weight, 4, makes the two
# terms equal at the start (D's decoder on 8 training batches: squared error 0.0269, distance 0.0067).
#   radarsfd train-decoder --config config/train_decoder_adapted_distance_every_d2x4.yaml [--resume]
#   radarsfd train-decoder --config config/train_decoder_adapted_distance_every_d2x4.yaml --assemble runs/cand37_B
base: train_decoder_adapted_every_d2x4.yaml
run_dir: runs/decoder_adapted_distance_every_d2x4
training:
  predicted_distance_weight: 4.0
  distance_clip_m: 0.5
