# Ablation (RadarSFD Table II): radar conditioning by cross-attention to radar-BEV tokens instead of
# latent concatenation (4-channel U-Net input; the SD2 prior's conv_in is used unwidened).
base: paper.yaml
run_dir: runs/ablation_cross_attn
model:
  conditioning: cross_attn
  unet:
    preset: sd2
    pretrained_path: models/stable-diffusion-2/unet
  cond_encoder:
    hidden_channels: 64
