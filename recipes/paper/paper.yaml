# RadarSFD paper recipe (GPU): Marigold-initialised SD2 U-Net, frozen TAESD, concat conditioning,
# latent MSE + L1 + SSIM + LPIPS on decoded x0, v-prediction, zero terminal SNR, 50 DDIM steps.
# Needs local dirs (nothing is downloaded):
#   models/taesd/                            diffusers AutoencoderTiny (madebyollin/taesd)
#   models/marigold-depth-v1-1/unet/         prs-eth/marigold-depth-v1-1 U-Net (8 in channels)
#   models/lpips/vgg16.safetensors, models/lpips/vgg_lin.safetensors   LPIPS-VGG weights
# Without the TAESD / Marigold dirs the models fall back to RANDOM init (warning in the log).
#   torchrun --nproc_per_node 4 -m radarsfd_core.cli train --config recipes/paper/paper.yaml
run_dir: runs/paper_recipe
seed: 0
data:
  source: radarhd
  every: 1
  val_every: 10
  max_val_frames: 200
  lidar_target: binary
autoencoder:
  path: models/taesd
  preset: taesd              # random fallback when models/taesd is absent
latent_cache:
  enabled: true
  dir: cache/latents
  batch_size: 64
model:
  mode: diffusion
  conditioning: concat
  alignment: resize_bev
  unet:
    preset: marigold
    init: auto
    pretrained_path: models/marigold-depth-v1-1/unet
schedule:
  num_train_timesteps: 1000
  beta_schedule: scaled_linear
  prediction_type: v_prediction
  rescale_betas_zero_snr: true
  timestep_spacing: trailing
training:
  device: auto
  autocast: bf16
  batch_size: 16
  lr: 3.0e-5
  warmup_steps: 100
  max_steps: 30000
  one_step_fraction: 0.0
  latent_mse_weight: 1.0
  pixel_crop: [16, 32]
  ema_decay: 0.999
  grad_clip: 1.0
  num_workers: 4
  val_every_steps: 2000
  checkpoint_every_steps: 1000
  threads: null
pixel_loss:
  weight: 1.0
  l1: 1.0
  ssim: 0.5
  lpips: 0.1
  lpips_vgg_weights: models/lpips/vgg16.safetensors
  lpips_lin_weights: models/lpips/vgg_lin.safetensors
inference:
  num_inference_steps: 50
  ensemble_size: 1
  init_noise: gaussian
validation:
  thresholds: [0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
  batch_size: 16
