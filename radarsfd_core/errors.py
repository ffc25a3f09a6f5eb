"""Domain errors of radarsfd_core.

Every error a user can trigger with bad input derives from :class:`RadarSFDError` and
also from the builtin it specialises (mostly ``ValueError``), so callers may catch
either. Messages name the offending argument and value.
"""

from __future__ import annotations


class RadarSFDError(Exception):
    """Base class of all radarsfd_core errors."""


class ConfigError(RadarSFDError, ValueError):
    """A radar, model or training configuration is missing, malformed or inconsistent."""


class AdcFormatError(RadarSFDError, ValueError):
    """Raw ADC bytes or a frame carrier do not match the expected layout."""


class BevFormatError(RadarSFDError, ValueError):
    """A BEV image has the wrong shape, dtype or contains non-finite values."""


class DatasetError(RadarSFDError, ValueError):
    """A dataset root, split or file is missing or malformed."""


class CheckpointError(RadarSFDError, ValueError):
    """A model checkpoint is missing, corrupt or does not match its config."""


class MessageFormatError(RadarSFDError, ValueError):
    """A ROS message payload (PointCloud2, OccupancyGrid, Image) does not match its declared layout."""


class BagError(RadarSFDError, ValueError):
    """A ROS bag is missing topics, truncated, or carries messages we cannot decode."""


class SimulationError(RadarSFDError, ValueError):
    """A simulator scene or trajectory request cannot be fulfilled."""
