"""``radarsfd demo`` and the real RadarHD sample it ships: both parts run, the sample is the rule applied, installed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from radarsfd_core import cli
from radarsfd_core.errors import DatasetError
from radarsfd_core.eval.real_sample import (
    SAMPLE_FIRST_INDEX,
    SAMPLE_FRAMES,
    SAMPLE_TRAJECTORY,
    build_sample,
    sample_pairs,
    shipped_sample_root,
)
from radarsfd_core.io.datasets.radarhd import radarhd_prediction_path

REPO_ROOT = Path(__file__).resolve().parents[3]
#: what ../shared/README.md allows the repository to carry, and "a few MB at most"
MAX_SAMPLE_FRAMES = 100
MAX_SAMPLE_BYTES = 2_000_000


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    from radarsfd_core.model.pipelines.testing import make_tiny_pipeline

    path = tmp_path_factory.mktemp("models") / "tiny-seed0"
    make_tiny_pipeline(0).save_pretrained(path)
    return path


def test_shipped_sample_is_consecutive_real_frames_with_radarhd_predictions():
    root = shipped_sample_root()
    pairs = sample_pairs()
    assert len(pairs) == SAMPLE_FRAMES <= MAX_SAMPLE_FRAMES
    assert {p.traj for p in pairs} == {SAMPLE_TRAJECTORY}
    assert [p.index for p in pairs] == list(range(SAMPLE_FIRST_INDEX, SAMPLE_FIRST_INDEX + SAMPLE_FRAMES))
    with_prediction = [p.index for p in pairs if radarhd_prediction_path(root, p.traj, p.index).is_file()]
    assert with_prediction == [i for i in range(SAMPLE_FIRST_INDEX, SAMPLE_FIRST_INDEX + SAMPLE_FRAMES) if i % 5 == 0]
    files = _tree(root)
    assert sum(len(b) for b in files.values()) < MAX_SAMPLE_BYTES
    assert len(files) == 2 * SAMPLE_FRAMES + len(with_prediction) + 1  # radar, lidar, predictions, README
    readme = files["README.md"].decode()
    assert "Prabhakara" in readme and "High Resolution Point Clouds from mmWave Radar" in readme  # the citation


def test_shipped_sample_is_the_rule_applied_to_the_radarhd_data(radarhd_root, tmp_path):
    """Rebuilt from the RadarHD clone, the sample is byte for byte the shipped one (README included)."""
    summary = build_sample(radarhd_root, tmp_path / "sample")
    assert (summary.frames, summary.predictions) == (100, 20)
    assert _tree(tmp_path / "sample") == _tree(shipped_sample_root())
    with pytest.raises(DatasetError, match="exists already"):
        build_sample(radarhd_root, tmp_path / "sample")


def test_a_partial_sample_is_refused_naming_the_missing_frame(tmp_path):
    import shutil

    copy = tmp_path / "partial"
    shutil.copytree(shipped_sample_root(), copy)
    (copy / "dataset_5" / "test" / "radar" / f"R_{SAMPLE_TRAJECTORY}_57.png").unlink()
    (copy / "dataset_5" / "test" / "lidar" / f"L_{SAMPLE_TRAJECTORY}_57.png").unlink()
    with pytest.raises(DatasetError, match="index 57"):
        sample_pairs(copy)


def test_the_sample_is_installed_with_the_package(tmp_path):
    """setup.py's package data carries every sample file into a build (pip and colcon install from it)."""
    subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(tmp_path)], cwd=REPO_ROOT,
                   check=True, capture_output=True)
    built = tmp_path / "radarsfd_core" / "data" / "radarhd_sample"
    assert _tree(built) == _tree(shipped_sample_root())


def test_demo_runs_the_real_sample_then_the_labelled_simulated_plumbing(tiny_model, tmp_path, capsys):
    out = tmp_path / "demo"
    rc = cli.main(["demo", "--out", str(out), "--model", str(tiny_model), "--every", "25", "--sim-frames", "1",
                   "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    real_part, _, sim_part = printed.partition("SIMULATED PLUMBING")
    for label in ("RadarSFD (ours)", "RadarHD, 41 frames", "radar input", "CA-CFAR", "4 frames with a RadarHD prediction",
                  "all 4 sample frames scored", "median of 4 frames after 2 warm-up", "backend", "precision"):
        assert label in real_part, label
    assert sim_part, "the simulated run must be reported, under its own label"
    assert "1 x /radarsfd/points" in sim_part and "No scores shown" in sim_part
    assert "CD mean" not in sim_part and "cd_mean" not in sim_part, "simulated scores must not be reported"

    metrics = json.loads((out / "real_sample" / "metrics.json").read_text())
    assert metrics["frames"] == 4 and set(metrics["methods"]) == {"radarsfd", "radarhd", "radar_input", "cfar"}
    assert metrics["all_frames"]["frames"] == 4 and set(metrics["all_frames"]["methods"]) == {"radarsfd", "radar_input", "cfar"}
    assert {"backend", "precision", "steps", "samples"} <= set(metrics["settings"])
    assert set(metrics["latency_ms"]["total_ms"]) == {"mean", "median", "p95", "max"}
    for name in ("real_sample/cdf.png", "real_sample/frames.png", "real_sample/all_frames/cdf.png"):
        assert (out / name).stat().st_size > 1000, name
    assert (out / "simulated" / "input_bag").is_dir() and (out / "simulated" / "output_bag").is_dir()

    assert cli.main(["demo", "--out", str(out), "--model", str(tiny_model), "--sim-frames", "0"]) == 2
    assert "exists from an earlier run" in capsys.readouterr().err


def test_demo_with_a_missing_model_fails_before_writing(tmp_path, capsys):
    out = tmp_path / "d"
    assert cli.main(["demo", "--out", str(out), "--model", str(tmp_path / "no_model")]) == 2
    err = capsys.readouterr().err
    assert "no_model" in err and "does not exist" in err
    assert not out.exists()
