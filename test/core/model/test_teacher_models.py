"""The teachers kept in the repository (``teachers/``): the files a distillation's masks come from.

A teacher's masks are labelled by the sha256 of its weight and config files (``distill-targets``
records them in ``teacher.json`` and refuses a folder from another teacher), so a teacher that
changed after its figures were taken would silently label other masks. Each teacher records its
files' hashes in ``weights_sha256.json``; the files must still match, its documented setting must
carry its own calibrated ramp, and that setting must run.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from radarsfd_core.model.pipelines.pipeline_config import setting_key
from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config
from radarsfd_core.training.distill_targets import teacher_fingerprint

REPO = Path(__file__).resolve().parents[3]
TEACHERS = sorted(p.parent for p in (REPO / "teachers").glob("*/pipeline_config.json"))
RECORD = "weights_sha256.json"

pytestmark = pytest.mark.skipif(not TEACHERS, reason="no teacher under teachers/")


def _record(teacher: Path) -> dict:
    return json.loads((teacher / RECORD).read_text())


@pytest.mark.parametrize("teacher", TEACHERS, ids=lambda p: p.name)
def test_teacher_files_are_the_recorded_ones(teacher):
    recorded = _record(teacher)["files"]
    actual = {k: v for k, v in teacher_fingerprint(teacher).items() if k != RECORD}
    assert actual == recorded, f"{teacher.name}: its files no longer match {RECORD}"


@pytest.mark.parametrize("teacher", TEACHERS, ids=lambda p: p.name)
def test_teacher_setting_has_its_own_ramp_and_runs(teacher):
    from radarsfd_core.frame_processing import FrameProcessor

    steps, samples = _record(teacher)["setting"]
    config = load_pipeline_config(teacher)
    key = setting_key(steps, samples)
    near, far = config.point_thresholds[key], config.point_thresholds_far[key]
    assert 0.0 <= near < far < 1.0
    processor = FrameProcessor(teacher, steps=steps, samples=samples, backend="torch", torch_threads=1)
    radar = np.random.default_rng(0).integers(0, 256, (256, 64), dtype=np.uint8)
    result = processor.densify_bev(radar)
    assert result.bev.shape == (256, 512) and np.isfinite(result.bev).all()
