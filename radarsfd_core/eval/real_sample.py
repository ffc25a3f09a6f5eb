"""The real RadarHD sample shipped with the package, and the rule that builds it from a RadarHD clone.

The demo and the shipped-model gate score the product on real radar frames without ``../shared``
or a RadarHD download, so a small sample travels with the package (``radarsfd_core/data/radarhd_sample``,
installed as package data, so it is there after ``pip install`` and ``colcon build`` alike).

The rule (:data:`SAMPLE_RULE`) is fixed in advance and never chosen by a result: the first
trajectory of the RadarHD test split (117), the :data:`SAMPLE_FRAMES` consecutive frames that start
at index 40, the first index RadarHD's 41-frame network has a prediction for. Every 5th of them
carries RadarHD's published prediction (20 of 100). The sample keeps the RadarHD layout, so the
ordinary loaders (:func:`radarsfd_core.io.datasets.radarhd.list_pairs`, ``radarsfd evaluate
--radarhd``) read it unchanged::

    radarhd_sample/README.md                                        rule, source, citation
    radarhd_sample/dataset_5/test/radar/R_117_<idx>.png             radar BEV, uint8 256 x 64
    radarhd_sample/dataset_5/test/lidar/L_117_<idx>.png             lidar BEV, uint8 256 x 512
    radarhd_sample/logs/13_1_20220320-034822/test_imgs/120_117_<idx>_pred.png   RadarHD's prediction

Files are copied byte for byte; :func:`build_sample` rebuilds the whole folder (README included)
from a RadarHD root, so the shipped copy can be checked against its source.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import NamedTuple

from radarsfd_core.errors import DatasetError
from radarsfd_core.io.datasets.radarhd import (
    RADARHD_PREDICTION_DIR,
    RadarHDPair,
    list_pairs,
    radarhd_prediction_path,
)

__all__ = [
    "RADARHD_CITATION",
    "SAMPLE_FIRST_INDEX",
    "SAMPLE_FRAMES",
    "SAMPLE_RULE",
    "SAMPLE_TRAJECTORY",
    "SampleSummary",
    "build_sample",
    "sample_pairs",
    "shipped_sample_root",
]

#: the first of the 9 shared RadarHD test trajectories (117 132 227 230 233 237 242 246 248)
SAMPLE_TRAJECTORY = 117
#: RadarHD stacks 41 frames, so its published predictions start at frame index 40
SAMPLE_FIRST_INDEX = 40
#: consecutive frames in the sample (the most the data may be redistributed as, and a few seconds of the 20 Hz stream)
SAMPLE_FRAMES = 100
SAMPLE_RULE = (
    f"RadarHD test trajectory {SAMPLE_TRAJECTORY} (the first of the test split), the {SAMPLE_FRAMES} consecutive "
    f"frames with index {SAMPLE_FIRST_INDEX} to {SAMPLE_FIRST_INDEX + SAMPLE_FRAMES - 1} ({SAMPLE_FIRST_INDEX} is the "
    "first index RadarHD's 41-frame network predicts); every frame's radar and lidar image, and RadarHD's published "
    "prediction where one exists (every 5th frame)"
)
RADARHD_CITATION = (
    'A. Prabhakara et al., "High Resolution Point Clouds from mmWave Radar", IEEE International Conference '
    "on Robotics and Automation (ICRA), 2023 (RadarHD, https://github.com/akarsh-prabhakara/RadarHD)"
)
_README = f"""# RadarHD sample (real radar, shipped for the demo and the shipped-model gate)

{SAMPLE_FRAMES} real TI AWR1843BOOST radar frames with their Ouster OS0-64 lidar images and RadarHD's
own published predictions, copied byte for byte from the RadarHD `dataset_5` test split and
`logs/13_1_20220320-034822/test_imgs` (epoch-120 predictions from 41 stacked frames), in the
RadarHD layout.

Rule (fixed in advance, never chosen by a result): {SAMPLE_RULE}.

Rebuild from a RadarHD clone: `radarsfd demo --build-sample DIR --radarhd ROOT`
(`radarsfd_core.eval.real_sample.build_sample`).

Formats: `R_*.png` uint8 256 x 64 (rows range linspace(0, 10.8, 256) m, columns azimuth
linspace(-90, 90, 64) deg, column 0 = right); `L_*.png` and `*_pred.png` uint8 256 x 512, same axes.

Source and citation (research reference data; the RadarHD repository carries no licence file):
{RADARHD_CITATION}
"""


class SampleSummary(NamedTuple):
    """What :func:`build_sample` wrote."""

    root: Path
    frames: int  # radar / lidar pairs
    predictions: int  # RadarHD predictions among them
    bytes: int  # all files, README included


def shipped_sample_root() -> Path:
    """The sample installed with the package (DatasetError when the installation lacks it)."""
    root = Path(__file__).resolve().parents[1] / "data" / "radarhd_sample"
    if not (root / "dataset_5" / "test" / "radar").is_dir():
        raise DatasetError(f"the shipped RadarHD sample is missing at {root} (reinstall the package)")
    return root


def sample_pairs(root: str | Path | None = None) -> list[RadarHDPair]:
    """The sample's frames in ``root`` (a RadarHD clone or the shipped sample; default: shipped), in order.

    Raises DatasetError when any frame of the rule is missing, so a partial copy is never scored.
    """
    root = shipped_sample_root() if root is None else Path(root)
    wanted = range(SAMPLE_FIRST_INDEX, SAMPLE_FIRST_INDEX + SAMPLE_FRAMES)
    pairs = [p for p in list_pairs(root, "test", trajs=[SAMPLE_TRAJECTORY]) if p.index in wanted]
    missing = sorted(set(wanted) - {p.index for p in pairs})
    if missing:
        raise DatasetError(
            f"{root}: trajectory {SAMPLE_TRAJECTORY} lacks {len(missing)} sample frames (first: index {missing[0]})"
        )
    return pairs


def build_sample(radarhd_root: str | Path, out: str | Path) -> SampleSummary:
    """Copy the sample's files (:data:`SAMPLE_RULE`) from ``radarhd_root`` into the new directory ``out``."""
    out = Path(out)
    if out.exists():
        raise DatasetError(f"--build-sample: {out} exists already; choose a new directory")
    pairs = sample_pairs(radarhd_root)
    radar_dir, lidar_dir = out / "dataset_5" / "test" / "radar", out / "dataset_5" / "test" / "lidar"
    pred_dir = out / RADARHD_PREDICTION_DIR
    for d in (radar_dir, lidar_dir, pred_dir):
        d.mkdir(parents=True)
    predictions = 0
    for pair in pairs:
        shutil.copyfile(pair.radar_path, radar_dir / pair.radar_path.name)
        shutil.copyfile(pair.lidar_path, lidar_dir / pair.lidar_path.name)
        pred = radarhd_prediction_path(radarhd_root, pair.traj, pair.index)
        if pred.is_file():
            shutil.copyfile(pred, pred_dir / pred.name)
            predictions += 1
    if predictions == 0:
        raise DatasetError(f"{radarhd_root}: no RadarHD prediction for the sample frames (is {RADARHD_PREDICTION_DIR} there?)")
    (out / "README.md").write_text(_README)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return SampleSummary(out, len(pairs), predictions, size)
