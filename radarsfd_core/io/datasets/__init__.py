"""Dataset readers: RadarHD ``dataset_5`` layout, pairs from a user's bags, and helpers shared by training and evaluation."""

from radarsfd_core.io.datasets.bag_pairs import (
    HELDOUT_DIR,
    MANIFEST,
    TRAIN_DIR,
    BagPairsSummary,
    pairs_from_bags,
    read_bag_pairs_manifest,
)
from radarsfd_core.io.datasets.lidar_labels import LIDAR_Z_LIMIT_M, crop_lidar_radarhd, lidar_polar_image
from radarsfd_core.io.datasets.radarhd import (
    RadarHDPair,
    default_radarhd_root,
    list_pairs,
    load_png,
    radarhd_prediction_path,
    train_val_trajectories,
)

__all__ = [
    "HELDOUT_DIR",
    "LIDAR_Z_LIMIT_M",
    "MANIFEST",
    "TRAIN_DIR",
    "BagPairsSummary",
    "RadarHDPair",
    "crop_lidar_radarhd",
    "default_radarhd_root",
    "lidar_polar_image",
    "list_pairs",
    "load_png",
    "pairs_from_bags",
    "radarhd_prediction_path",
    "read_bag_pairs_manifest",
    "train_val_trajectories",
]
