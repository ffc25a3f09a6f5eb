"""Networks of the RadarSFD latent diffusion model (weights only, no noise maths, no pipeline).

- :mod:`~radarsfd_core.model.models.autoencoder`: the frozen TAESD-family BEV autoencoder
  (``diffusers.AutoencoderTiny``, scaling factor 1.0) and its loaders.
- :mod:`~radarsfd_core.model.models.unet`: the denoiser ``diffusers.UNet2DConditionModel`` presets
  (``marigold``, ``sd2``, CPU presets) and Marigold's conv_in widening rule.
- :mod:`~radarsfd_core.model.models.cond_encoder`: radar BEV -> cross-attention tokens.
"""

from radarsfd_core.model.models.autoencoder import (
    AE_PRESETS,
    autoencoder_fingerprint,
    build_autoencoder,
    load_autoencoder,
)
from radarsfd_core.model.models.cond_encoder import RadarTokenEncoder
from radarsfd_core.model.models.unet import UNET_PRESETS, build_unet, load_unet, widen_conv_in

__all__ = [
    "AE_PRESETS",
    "RadarTokenEncoder",
    "UNET_PRESETS",
    "autoencoder_fingerprint",
    "build_autoencoder",
    "build_unet",
    "load_autoencoder",
    "load_unet",
    "widen_conv_in",
]
