"""radarsfd_core: single-frame mmWave radar densification, without ROS.

Data path: ADC bytes -> complex cube -> polar radar BEV (RadarHD-identical) -> latent
-> denoise -> lidar-like polar BEV -> points / occupancy. Submodules hold one job each;
import them directly (``from radarsfd_core.radar import geometry``), nothing here imports torch.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
