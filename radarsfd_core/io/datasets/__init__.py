"""Dataset readers: RadarHD ``dataset_5`` layout and helpers shared by training and evaluation."""

from radarsfd_core.io.datasets.radarhd import (
    RadarHDPair,
    default_radarhd_root,
    list_pairs,
    load_png,
    radarhd_prediction_path,
    train_val_trajectories,
)

__all__ = [
    "RadarHDPair",
    "default_radarhd_root",
    "list_pairs",
    "load_png",
    "radarhd_prediction_path",
    "train_val_trajectories",
]
