# Stage 2: the denoiser. cpu_small U-Net (3.75 M), concat conditioning, resize_latent alignment,
# x0 prediction on a zero-terminal-SNR trailing schedule, half of each batch at the single-step input
# (t = T, x_T = 0; Garcia et al. 2024), latent MSE + pixel loss through the frozen decoder from the
# start. Its best pipeline (runs/cpu_default/best) is the teacher of stages 3 and 6.
#   radarsfd train --config recipes/default/02_denoiser.yaml --build-cache-only   # the latent cache, resumable
#   radarsfd train --config recipes/default/02_denoiser.yaml [--resume]           # -> runs/cpu_default/best
run_dir: runs/cpu_default
seed: 0
data:
  source: radarhd
  every: 4            # 5 Hz of the 20 Hz frames: 4,779 pairs
  val_every: 10
  max_val_frames: 200
  lidar_target: binary
autoencoder:
  path: runs/ae_cpu/best     # stage 1
latent_cache:
  enabled: true
  dir: cache/latents
  batch_size: 16
model:
  mode: diffusion
  conditioning: concat
  alignment: resize_latent   # 8x cheaper radar encode than resize_bev
  unet:
    preset: cpu_small        # (32,64,128,128), 1 layer per block, no attention, ~3.7 M
    init: random
schedule:
  num_train_timesteps: 1000
  prediction_type: sample
  rescale_betas_zero_snr: true
  timestep_spacing: trailing
training:
  batch_size: 8
  lr: 3.0e-4
  warmup_steps: 200
  max_steps: 200000
  max_minutes: null
  one_step_fraction: 0.5     # half of each batch at the inference input (t = T, x_T = 0)
  latent_mse_weight: 1.0
  pixel_crop: [16, 32]       # latent crop -> 128x256 pixels through the frozen decoder
  ema_decay: 0.999
  grad_clip: 1.0
  val_every_steps: 1000
  checkpoint_every_steps: 500
  threads: 2
pixel_loss:
  weight: 1.0
  l1: 1.0
  pos_weight: 5.0
  ssim: 0.2
  dice: 0.5
inference:
  num_inference_steps: 1
  ensemble_size: 1
  init_noise: zero
validation:
  thresholds: [0.005, 0.01, 0.02, 0.03, 0.05, 0.1, 0.2, 0.3]
  batch_size: 8
