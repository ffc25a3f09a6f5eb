"""radarsfd calibrate-threshold: a sweep on real validation frames, written through PipelineConfig."""

from __future__ import annotations

import json

import pytest

from radarsfd_core.cli import main
from radarsfd_core.model.pipelines.radarsfd_pipeline import PIPELINE_CONFIG_NAME, load_pipeline_config
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline


@pytest.fixture()
def model_dir(tmp_path):
    path = tmp_path / "tiny"
    make_tiny_pipeline(0, point_threshold=0.5, info={"name": "tiny"}).save_pretrained(path)
    return path


def test_calibrate_writes_the_best_threshold_and_the_sweep(radarhd_root, model_dir, capsys):
    before = json.loads((model_dir / PIPELINE_CONFIG_NAME).read_text())
    rc = main(["calibrate-threshold", "--model", str(model_dir), "--radarhd", str(radarhd_root), "--every", "400",
               "--thresholds", "0.3,0.45,0.6", "--write", "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "<- best" in printed and "validation frames" in printed and "wrote point_threshold" in printed
    after = json.loads((model_dir / PIPELINE_CONFIG_NAME).read_text())
    sweep = after["info"]["threshold_sweep"]
    per = {float(k): v["cd_mean"] for k, v in sweep["per_threshold"].items()}
    assert sorted(per) == [0.3, 0.45, 0.6] and sweep["frames"] > 0 and sweep["every"] == 400
    assert set(sweep["val_trajs"]) == {119, 126, 128, 133}  # validation trajectories, never the test split
    assert after["point_threshold"] == min(per, key=per.get)
    # everything else is kept, and the file still loads through the config class
    assert {k: v for k, v in after.items() if k not in ("point_threshold", "info")} == \
           {k: v for k, v in before.items() if k not in ("point_threshold", "info")}
    assert after["info"]["name"] == "tiny"
    assert load_pipeline_config(model_dir).point_threshold == after["point_threshold"]


def test_calibrate_refuses_bad_input_before_work(model_dir, tmp_path, capsys):
    original = (model_dir / PIPELINE_CONFIG_NAME).read_text()
    assert main(["calibrate-threshold", "--model", str(model_dir), "--thresholds", "0.1,1.5", "--write"]) == 2
    assert "thresholds: expected values in [0, 1)" in capsys.readouterr().err
    assert main(["calibrate-threshold", "--model", str(model_dir), "--thresholds", "a,b"]) == 2
    assert "--thresholds: expected comma-separated numbers" in capsys.readouterr().err
    assert main(["calibrate-threshold", "--model", str(tmp_path / "none"), "--write"]) == 2
    assert "model_dir" in capsys.readouterr().err
    assert (model_dir / PIPELINE_CONFIG_NAME).read_text() == original


def test_calibrate_another_setting_writes_its_own_entry(radarhd_root, model_dir, capsys):
    """A threshold found for K = 4 goes to point_thresholds["1x4"]; the default's (K = 1) stays, and
    FrameProcessor picks each setting's threshold, following the setting when it changes."""
    from radarsfd_core.frame_processing import FrameProcessor

    assert main(["calibrate-threshold", "--model", str(model_dir), "--radarhd", str(radarhd_root), "--every", "400",
                 "--thresholds", "0.3,0.45", "--samples", "4", "--write", "--no-progress"]) == 0
    assert "wrote point_thresholds['1x4']" in capsys.readouterr().out
    after = load_pipeline_config(model_dir)
    assert after.point_threshold == 0.5 and set(after.point_thresholds) == {"1x4"}
    assert after.point_thresholds["1x4"] in (0.3, 0.45) and "1x4" in after.info["threshold_sweeps"]
    k4 = after.point_thresholds["1x4"]
    proc = FrameProcessor(model_dir, backend="torch")
    assert proc.settings.point_threshold == 0.5
    assert proc.update(samples=4).point_threshold == k4            # follows the setting
    assert proc.update(point_threshold=0.2).point_threshold == 0.2  # an explicit one sticks ...
    assert proc.update(samples=1).point_threshold == 0.2
    assert proc.update(point_threshold=None, samples=4).point_threshold == k4  # ... until None returns it
    assert FrameProcessor(model_dir, backend="torch", samples=4).settings.point_threshold == k4


def test_the_cd_plus_mhd_criterion_picks_the_lowest_sum(radarhd_root, model_dir, capsys):
    assert main(["calibrate-threshold", "--model", str(model_dir), "--radarhd", str(radarhd_root), "--every", "400",
                 "--thresholds", "0.3,0.45,0.6", "--criterion", "cd+mhd", "--write", "--no-progress"]) == 0
    assert "lowest CD+MHD wins" in capsys.readouterr().out
    after = load_pipeline_config(model_dir)
    sweep = after.info["threshold_sweep"]
    total = {float(k): v["cd_mean"] + v["mhd_mean"] for k, v in sweep["per_threshold"].items()}
    assert sweep["criterion"] == "cd+mhd" and after.point_threshold == min(total, key=total.get)
    with pytest.raises(SystemExit):  # argparse names the choices
        main(["calibrate-threshold", "--model", str(model_dir), "--criterion", "mhd"])
    assert "invalid choice: 'mhd'" in capsys.readouterr().err


def test_the_criteria_choose_differently_where_cd_and_mhd_disagree():
    from radarsfd_core.errors import ConfigError
    from radarsfd_core.eval.threshold_calibration import choose_threshold

    sweep = {0.005: {"cd_mean": 0.189, "mhd_mean": 0.141}, 0.05: {"cd_mean": 0.194, "mhd_mean": 0.130},
             0.3: {"cd_mean": 0.215, "mhd_mean": 0.126}}
    assert choose_threshold(sweep, "cd") == 0.005
    assert choose_threshold(sweep, "cd+mhd") == 0.05
    with pytest.raises(ConfigError, match="criterion"):
        choose_threshold(sweep, "mhd")


def test_validation_sweeps_choose_their_threshold_by_the_configured_criterion():
    """``validation.criterion`` reaches the trainers' threshold sweep: on this frame CD alone picks 0.7
    and CD + MHD picks 0.8 (0.035 / 0.000 against 0.032 / 0.042)."""
    import numpy as np
    from scipy.ndimage import gaussian_filter

    from radarsfd_core.training.validation import score_thresholds

    rng = np.random.default_rng(3)
    lidar = np.zeros((256, 512), np.uint8)
    for _ in range(4):
        r, c = rng.integers(20, 230), rng.integers(20, 490)
        lidar[r - 2:r + 2, c - 20:c + 20] = 255
    bev = gaussian_filter((lidar > 0).astype(np.float32), 6) * 3 + rng.random((256, 512)).astype(np.float32) * 0.3
    thresholds = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
    assert score_thresholds([np.clip(bev, 0, 1)], [lidar], thresholds)["threshold"] == 0.7
    by_both = score_thresholds([np.clip(bev, 0, 1)], [lidar], thresholds, "cd+mhd")
    assert by_both["threshold"] == 0.8 and by_both["mhd_mean"] == by_both["per_threshold"][0.8]["mhd_mean"]


def test_far_thresholds_add_ramps_and_write_the_best(radarhd_root, model_dir, capsys):
    """Ramps from each threshold up to each far end compete with the constants; the winner is written
    as point_threshold (and point_threshold_far, or None for a constant), with every ramp's figures."""
    from radarsfd_core.eval.threshold_calibration import CRITERIA

    assert main(["calibrate-threshold", "--model", str(model_dir), "--radarhd", str(radarhd_root), "--every", "400",
                 "--thresholds", "0.05,0.3", "--far-thresholds", "0.2,0.6", "--criterion", "cd+mhd", "--write",
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "3 ramps (threshold at 0 m -> at 10.8 m)" in printed
    after = load_pipeline_config(model_dir)
    sweep = after.info["threshold_sweep"]
    assert sorted(sweep["per_ramp"]) == ["0.05:0.2", "0.05:0.6", "0.3:0.6"]  # only far ends above the near one
    score = {**{(float(k), None): CRITERIA["cd+mhd"](v) for k, v in sweep["per_threshold"].items()},
             **{tuple(map(float, k.split(":"))): CRITERIA["cd+mhd"](v) for k, v in sweep["per_ramp"].items()}}
    assert (after.point_threshold, after.point_threshold_far) == min(score, key=score.get)
    assert sweep["per_ramp"]["0.05:0.6"] != sweep["per_threshold"]["0.05"]  # a ramp is scored as itself


def test_another_setting_gets_its_own_ramp_and_the_processor_follows_it(radarhd_root, model_dir, capsys):
    """A ramp found for K = 4 is written as point_thresholds["1x4"] (0 m) and point_thresholds_far["1x4"]
    (10.8 m); the default's threshold stays; FrameProcessor at K = 4 publishes that ramp; a later sweep
    that a constant wins removes the far entry rather than leave a stale ramp behind."""
    from dataclasses import replace

    from radarsfd_core.eval.threshold_calibration import CRITERIA
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.model.pipelines.radarsfd_pipeline import write_pipeline_config

    args = ["calibrate-threshold", "--model", str(model_dir), "--radarhd", str(radarhd_root), "--every", "400",
            "--samples", "4", "--criterion", "cd+mhd", "--write", "--no-progress"]
    # a constant far below the tiny model's BEV values cannot compete with ramps that reach them
    assert main(args + ["--thresholds", "0.0005,0.3", "--far-thresholds", "0.5,0.6"]) == 0
    out = capsys.readouterr().out
    after = load_pipeline_config(model_dir)
    sweep = after.info["threshold_sweeps"]["1x4"]
    score = {**{(float(k), None): CRITERIA["cd+mhd"](v) for k, v in sweep["per_threshold"].items()},
             **{tuple(map(float, k.split(":"))): CRITERIA["cd+mhd"](v) for k, v in sweep["per_ramp"].items()}}
    best = min(score, key=score.get)
    assert best[1] is not None, "the fixture's sweep must be won by a ramp for this test to mean anything"
    assert (after.point_thresholds["1x4"], after.point_thresholds_far["1x4"]) == best
    assert "point_thresholds_far['1x4']" in out
    assert (after.point_threshold, after.point_threshold_far) == (0.5, None)  # the default's is untouched
    settings = FrameProcessor(model_dir, backend="torch", samples=4).settings
    assert (settings.point_threshold, settings.point_threshold_far) == best
    proc = FrameProcessor(model_dir, backend="torch")
    assert proc.settings.point_threshold_far is None
    updated = proc.update(samples=4)                                    # a running processor follows it too
    assert (updated.point_threshold, updated.point_threshold_far) == best
    assert proc.update(samples=1).point_threshold_far is None            # and back to the default's constant
    # a sweep without ramps writes a constant and drops the stale far end
    assert main(args + ["--thresholds", "0.3,0.45"]) == 0
    capsys.readouterr()
    again = load_pipeline_config(model_dir)
    assert "1x4" not in again.point_thresholds_far and again.threshold_far_for(1, 4) is None
    # another setting's ramp survives a sweep of K = 4
    write_pipeline_config(model_dir, replace(again, point_thresholds={**again.point_thresholds, "2x4": 0.1},
                                             point_thresholds_far={"2x4": 0.6}))
    assert main(args + ["--thresholds", "0.3"]) == 0
    assert load_pipeline_config(model_dir).point_thresholds_far == {"2x4": 0.6}


def test_far_thresholds_are_refused_where_no_ramp_can_be(model_dir, capsys):
    original = (model_dir / PIPELINE_CONFIG_NAME).read_text()
    assert main(["calibrate-threshold", "--model", str(model_dir), "--thresholds", "0.3,0.5", "--far-thresholds",
                 "0.2", "--write"]) == 2
    assert "no ramp rises" in capsys.readouterr().err
    assert main(["calibrate-threshold", "--model", str(model_dir), "--far-thresholds", "x"]) == 2
    assert "--far-thresholds: expected comma-separated numbers" in capsys.readouterr().err
    assert (model_dir / PIPELINE_CONFIG_NAME).read_text() == original


def test_the_chosen_threshold_is_reported_per_trajectory(radarhd_root, model_dir, capsys):
    """The chosen ramp's figures on each validation trajectory alone, weighted by their frame counts,
    give back its figures over all frames: the per-trajectory table is the same scoring, split."""
    assert main(["calibrate-threshold", "--model", str(model_dir), "--radarhd", str(radarhd_root), "--every", "200",
                 "--thresholds", "0.05,0.3", "--far-thresholds", "0.6", "--criterion", "cd+mhd", "--write",
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    after = load_pipeline_config(model_dir)
    sweep = after.info["threshold_sweep"]
    per = sweep["chosen_per_trajectory"]
    assert len(per) >= 2 and set(map(int, per)) <= {119, 126, 128, 133}
    assert sum(m["frames"] for m in per.values()) == sweep["frames"]
    near, far = after.point_threshold, after.point_threshold_far
    chosen = sweep["per_threshold"][str(near)] if far is None else sweep["per_ramp"][f"{near}:{far}"]
    for key in ("cd_mean", "mhd_mean"):
        weighted = sum(m[key] * m["frames"] for m in per.values()) / sweep["frames"]
        assert weighted == pytest.approx(chosen[key], rel=1e-9)
    assert "the chosen threshold on each trajectory:" in printed and f"trajectory {min(map(int, per))} (" in printed


def test_eval_does_not_import_training_and_the_old_name_still_works():
    """eval/threshold_calibration and training/validation used to import each other (score_thresholds
    lived in training, choose_threshold in eval). The sweep is eval's now; training re-exports it, and
    no module of radarsfd_core/eval imports radarsfd_core.training, at the top or inside a function."""
    import ast
    from pathlib import Path

    import radarsfd_core.eval as eval_pkg
    from radarsfd_core.eval import threshold_calibration
    from radarsfd_core.training import validation

    assert validation.score_thresholds is threshold_calibration.score_thresholds
    assert "score_thresholds" in threshold_calibration.__all__ and "score_thresholds" in validation.__all__
    offenders = []
    for path in sorted(Path(eval_pkg.__file__).parent.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.name}:{node.lineno} {n}" for n in names if n.startswith("radarsfd_core.training")]
    assert offenders == [], offenders
