"""Choose a model's point threshold on the validation split (never test), and store it in the model.

The validation split is the held-out *training* trajectories (``train_val_trajectories``): the
model densifies every ``every``-th of their frames once, with its default steps and samples (or
the setting asked for), through :class:`~radarsfd_core.frame_processing.FrameProcessor` (the node's code); every candidate
threshold is scored with the RadarHD protocol; the lowest CD mean wins (``criterion="cd"``), or
the lowest sum of the CD and MHD means (``"cd+mhd"``: both figures count, as in the product's
accuracy bars, and a slightly higher threshold often buys a large MHD gain for a small CD cost).
``write`` stores it as
``point_threshold`` in ``MODEL/pipeline_config.json`` through :class:`PipelineConfig` (validated,
the one writer of that file), with the sweep under ``info.threshold_sweep``; another setting's
threshold goes to ``point_thresholds["STEPSxK"]`` (sweep under ``info.threshold_sweeps``), which
``FrameProcessor`` uses whenever that setting runs with the model's threshold.

``far_thresholds`` adds ramps to the candidates: a threshold that is NEAR at 0 m and rises
linearly to FAR at 10.8 m (``geometry.point_threshold_rows``), for every NEAR of ``thresholds``
and every FAR above it. A ramp that wins is written as ``point_threshold`` = NEAR and
``point_threshold_far`` = FAR (a constant that wins writes ``point_threshold_far`` None); for
another setting, ``point_thresholds["STEPSxK"]`` = NEAR and ``point_thresholds_far["STEPSxK"]`` =
FAR (a constant removes that entry). Each setting's ramp is its own: a K-sample mean is not the
near-binary single sample, and its best cut at each range differs.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, Sequence

import numpy as np

from radarsfd_core.errors import ConfigError

if TYPE_CHECKING:
    from radarsfd_core.frame_processing import FrameProcessor

__all__ = ["CRITERIA", "DEFAULT_THRESHOLDS", "ThresholdCalibration", "ValidationOutputs", "calibrate_point_threshold",
           "check_criterion", "check_far_thresholds", "check_thresholds", "choose_threshold", "chosen_per_trajectory",
           "format_calibration", "ramp_candidates", "ramp_key", "score_ramps", "score_thresholds", "validation_outputs"]

DEFAULT_THRESHOLDS = (0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)
#: how the sweep picks its threshold: the figure to minimise over the candidates
CRITERIA = {"cd": lambda m: m["cd_mean"], "cd+mhd": lambda m: m["cd_mean"] + m["mhd_mean"]}


class ThresholdCalibration(NamedTuple):
    """The sweep: per-threshold RadarHD summaries, the chosen threshold, and where it went."""

    threshold: float
    per_threshold: dict[float, dict[str, float]]
    frames: int
    val_trajs: list[int]
    every: int
    written_to: Path | None
    written_field: str | None = None  # "point_threshold" or 'point_thresholds["1x4"]': what was written
    criterion: str = "cd"
    threshold_far: float | None = None  # the chosen ramp's far end; None = the constant ``threshold``
    per_ramp: dict[tuple[float, float], dict[str, float]] | None = None  # (near, far) -> summary
    #: the chosen threshold's summary on each validation trajectory alone, with its frame count: a
    #: choice that wins on the mean but loses on a trajectory shows it here
    per_trajectory: dict[int, dict[str, float]] | None = None


class ValidationOutputs(NamedTuple):
    """One model setting's outputs on the validation frames, with their lidar images."""

    bevs: list[np.ndarray]  # float32 (256, 512) ensemble means
    spreads: list[np.ndarray]  # float32 (256, 512) ensemble standard deviations
    lidars: list[np.ndarray]  # uint8 (256, 512) lidar polar images
    inference_ms: list[float]  # model time of each frame
    val_trajs: list[int]
    frame_trajs: list[int]  # the trajectory of each frame


def validation_outputs(processor: "FrameProcessor", radarhd_root: str | Path | None = None, every: int = 10,
                       progress: bool = True, pairs: str | Path | None = None) -> ValidationOutputs:
    """Densify every ``every``-th frame of the validation trajectories with ``processor``'s settings.

    The validation trajectories are held-out *training* trajectories (``train_val_trajectories``),
    never test ones: every choice made from these outputs stays off the test split. ``pairs``: a
    folder of pair files instead (a user's held-out stretches, ``radarsfd pairs-from-bag``); each file
    is one trajectory, numbered in file order, and a folder of one file is cut into its two halves in
    time, so the confidence fit still has two parts to cross-check.
    """
    from tqdm import tqdm

    if every < 1:
        raise ConfigError(f"every: expected >= 1, got {every}")
    if pairs is not None:
        return _pair_file_outputs(processor, Path(pairs), every, progress)
    from radarsfd_core.io.datasets.radarhd import default_radarhd_root, list_pairs, load_png, train_val_trajectories

    root = Path(radarhd_root) if radarhd_root is not None else default_radarhd_root()
    _, val_trajs = train_val_trajectories(root)
    frames = list_pairs(root, "train", trajs=val_trajs, every=every)
    out = ValidationOutputs([], [], [], [], list(val_trajs), [])
    for pair in tqdm(frames, desc="validation frames", unit="frame", disable=not progress):
        _add_frame(out, processor, load_png(pair.radar_path), load_png(pair.lidar_path), int(pair.traj))
    return out


def _add_frame(out: ValidationOutputs, processor: "FrameProcessor", radar: np.ndarray, lidar: np.ndarray,
               traj: int) -> None:
    """Densify one validation frame into ``out`` with its lidar image and trajectory."""
    result = processor.densify_bev(radar)
    out.bevs.append(result.bev)
    out.spreads.append(result.spread)
    out.inference_ms.append(result.timings.inference_ms)
    out.lidars.append(lidar)
    out.frame_trajs.append(traj)


def _pair_file_outputs(processor: "FrameProcessor", folder: Path, every: int, progress: bool) -> ValidationOutputs:
    """:func:`validation_outputs` on the pair files of ``folder``."""
    from tqdm import tqdm

    from radarsfd_core.io.datasets.pair_files import list_pair_files, read_pair_file

    files = list_pair_files(folder, "validation pairs")
    out = ValidationOutputs([], [], [], [], list(range(len(files))), [])
    for number, path in enumerate(tqdm(files, desc="validation files", unit="file", disable=not progress)):
        radars, lidars = read_pair_file(path)
        for i in range(0, len(radars), every):
            _add_frame(out, processor, radars[i], lidars[i], number)
    if len(files) == 1 and len(out.bevs) >= 2:  # one stretch: its two halves in time
        half = len(out.bevs) // 2
        out.frame_trajs[:] = [0] * half + [1] * (len(out.bevs) - half)
        out.val_trajs[:] = [0, 1]
    return out


def check_thresholds(thresholds: Sequence[float]) -> list[float]:
    """Sorted unique candidates, each in [0, 1) (ConfigError otherwise)."""
    candidates = sorted({float(t) for t in thresholds})
    if not candidates or any(not 0.0 <= t < 1.0 for t in candidates):
        raise ConfigError(f"thresholds: expected values in [0, 1), got {list(thresholds)}")
    return candidates


def check_criterion(criterion: str, name: str = "criterion") -> None:
    """``criterion`` is one of :data:`CRITERIA` (``name``: the setting it came from, for the error)."""
    if criterion not in CRITERIA:
        raise ConfigError(f"{name}: expected one of {sorted(CRITERIA)}, got {criterion!r}")


def check_far_thresholds(far_thresholds: Sequence[float] | None) -> list[float]:
    """Sorted unique far ends, each in [0, 1) (ConfigError otherwise); [] for None."""
    if far_thresholds is None:
        return []
    return check_thresholds(far_thresholds)


def ramp_candidates(thresholds: Sequence[float], far_thresholds: Sequence[float]) -> list[tuple[float, float]]:
    """Every (near, far) pair with far above near: the ramps that rise with range."""
    return [(near, far) for near in thresholds for far in far_thresholds if far > near]


def ramp_key(near: float, far: float) -> str:
    """The JSON key of a ramp in ``info.threshold_sweep.per_ramp``: ``"NEAR:FAR"``."""
    return f"{near}:{far}"


def score_ramps(bevs: Sequence[np.ndarray], lidars: Sequence[np.ndarray], ramps: Sequence[tuple[float, float]],
                progress: bool = True) -> dict[tuple[float, float], dict[str, float]]:
    """RadarHD summaries of each (near, far) ramp over the frames (each lidar's points indexed once)."""
    from tqdm import tqdm

    from radarsfd_core.eval.metrics import score_polar_predictions, summarize
    from radarsfd_core.radar.geometry import point_threshold_rows, polar_uint8

    rows = {ramp: point_threshold_rows(*ramp) for ramp in ramps}
    scores: dict[tuple[float, float], list] = {ramp: [] for ramp in ramps}
    for bev, lidar in tqdm(list(zip(bevs, lidars)), desc="ramps", unit="frame", disable=not progress):
        frame = score_polar_predictions({ramp: polar_uint8(bev, rows[ramp]) for ramp in ramps}, lidar)
        for ramp, score in frame.items():
            scores[ramp].append(score)
    return {ramp: summarize(s) for ramp, s in scores.items()}


def score_thresholds(preds: Sequence[np.ndarray], gts: Sequence[np.ndarray], thresholds: Sequence[float],
                     criterion: str = "cd") -> dict[str, Any]:
    """Per-threshold summaries; ``threshold`` = the one that minimises ``criterion``, with its figures.

    The sweep both the calibration here and the trainers' validation (``training.validation``, which
    re-exports it) score with, so the two cannot pick a threshold by different rules.
    """
    from radarsfd_core.eval.metrics import score_polar_pair, summarize
    from radarsfd_core.radar.geometry import polar_uint8

    per: dict[float, dict[str, float]] = {}
    for thr in thresholds:
        scores = [score_polar_pair(polar_uint8(p, thr), g) for p, g in zip(preds, gts)]
        per[float(thr)] = summarize(scores)
    best_thr = choose_threshold(per, criterion)
    return dict(per_threshold=per, threshold=best_thr, **per[best_thr])


def choose_threshold(per_threshold: dict[float, dict[str, float]], criterion: str = "cd") -> float:
    """The candidate whose RadarHD summary minimises ``criterion`` (:data:`CRITERIA`; first on ties)."""
    check_criterion(criterion)
    return float(min(per_threshold, key=lambda t: CRITERIA[criterion](per_threshold[t])))


def calibrate_point_threshold(
    model_dir: str | Path,
    radarhd_root: str | Path | None = None,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    every: int = 10,
    write: bool = False,
    progress: bool = True,
    steps: int | None = None,
    samples: int | None = None,
    seed: int = 0,
    criterion: str = "cd",
    far_thresholds: Sequence[float] | None = None,
    pairs: str | Path | None = None,
) -> ThresholdCalibration:
    """Sweep ``thresholds`` on the validation frames of ``radarhd_root`` (module docstring).

    ``far_thresholds``: also sweep the ramps from each threshold up to each of these.
    ``pairs``: calibrate on this folder of pair files instead (:func:`validation_outputs`).

    ``steps`` / ``samples``: the sampling setting to calibrate (default: the model's). ``write``
    stores the model's default setting's threshold as ``point_threshold`` (ramp: and
    ``point_threshold_far``), another setting's as its ``point_thresholds["STEPSxK"]`` entry (ramp: and
    its ``point_thresholds_far`` entry), the default's threshold untouched.
    """
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.model.pipelines.pipeline_config import load_pipeline_config, setting_key, write_pipeline_config

    candidates = check_thresholds(thresholds)
    fars = check_far_thresholds(far_thresholds)
    check_criterion(criterion)
    if every < 1:
        raise ConfigError(f"every: expected >= 1, got {every}")
    # checks the model directory and the setting before any data is read
    processor = FrameProcessor(model_dir, steps=steps, samples=samples, seed=seed)
    config = processor.pipeline.config
    is_default = (processor.settings.steps, processor.settings.samples) == (config.num_inference_steps,
                                                                            config.ensemble_size)
    ramps = ramp_candidates(candidates, fars)
    if fars and not ramps:
        raise ConfigError(f"far_thresholds: none of {fars} is above a threshold of {candidates}: no ramp rises")
    outputs = validation_outputs(processor, radarhd_root, every, progress, pairs)
    sweep: dict[str, Any] = score_thresholds(outputs.bevs, outputs.lidars, candidates)
    per_ramp = score_ramps(outputs.bevs, outputs.lidars, ramps, progress) if ramps else {}
    frames, val_trajs = len(outputs.bevs), outputs.val_trajs
    best = choose_threshold(sweep["per_threshold"], criterion)
    best_far = None
    if per_ramp:
        ramp = min(per_ramp, key=lambda r: CRITERIA[criterion](per_ramp[r]))
        if CRITERIA[criterion](per_ramp[ramp]) < CRITERIA[criterion](sweep["per_threshold"][best]):
            best, best_far = ramp
    per_trajectory = chosen_per_trajectory(outputs, best, best_far)
    written = written_field = None
    if write:
        config = load_pipeline_config(processor.model_dir)
        key = setting_key(processor.settings.steps, processor.settings.samples)
        record = {"frames": frames, "val_trajs": list(val_trajs), "every": every, "criterion": criterion,
                  **({} if pairs is None else {"pairs": Path(pairs).name}),
                  "per_threshold": {str(k): v for k, v in sweep["per_threshold"].items()},
                  "chosen_per_trajectory": {str(k): v for k, v in per_trajectory.items()}}
        if per_ramp:
            record["per_ramp"] = {ramp_key(*r): v for r, v in per_ramp.items()}
        if is_default:
            # the model's default setting: its point_threshold (and the ramp's far end, or None)
            updated = replace(config, point_threshold=best, point_threshold_far=best_far,
                              info={**config.info, "threshold_sweep": record})
            written_field = "point_threshold" if best_far is None else "point_threshold, point_threshold_far"
        else:  # another setting: its own entry, the default's threshold untouched
            sweeps = {**config.info.get("threshold_sweeps", {}), key: record}
            fars_table = {k: v for k, v in config.point_thresholds_far.items() if k != key}
            if best_far is not None:
                fars_table[key] = best_far
            written_field = f"point_thresholds[{key!r}]" + ("" if best_far is None else f", point_thresholds_far[{key!r}]")
            updated = replace(config, point_thresholds={**config.point_thresholds, key: best},
                              point_thresholds_far=fars_table, info={**config.info, "threshold_sweeps": sweeps})
        written = write_pipeline_config(processor.model_dir, updated)
    return ThresholdCalibration(best, sweep["per_threshold"], frames, list(val_trajs), every, written,
                                written_field, criterion, best_far, per_ramp or None, per_trajectory)


def chosen_per_trajectory(outputs: ValidationOutputs, threshold: float,
                          threshold_far: float | None) -> dict[int, dict[str, float]]:
    """The RadarHD summary (and frame count) of one threshold or ramp on each trajectory's frames."""
    ramp = (threshold, threshold if threshold_far is None else threshold_far)
    result = {}
    for traj in sorted(set(outputs.frame_trajs)):
        idx = [i for i, t in enumerate(outputs.frame_trajs) if t == traj]
        summary = score_ramps([outputs.bevs[i] for i in idx], [outputs.lidars[i] for i in idx], [ramp],
                              progress=False)[ramp]
        result[traj] = {**summary, "frames": len(idx)}
    return result


def format_calibration(result: ThresholdCalibration) -> str:
    """The sweep as a table, the chosen threshold marked."""
    lines = [f"{result.frames} validation frames (every {result.every}th) of trajectories {result.val_trajs}, "
             f"lowest {result.criterion.upper()} wins"]
    for thr, m in result.per_threshold.items():
        mark = " <- best" if thr == result.threshold and result.threshold_far is None else ""
        lines.append(f"  threshold {thr:<6} CD {m['cd_mean']:.4f} / {m['cd_median']:.4f}  "
                     f"MHD {m['mhd_mean']:.4f} / {m['mhd_median']:.4f}{mark}")
    if result.per_ramp:
        score = CRITERIA[result.criterion]
        ranked = sorted(result.per_ramp, key=lambda r: score(result.per_ramp[r]))
        lines.append(f"{len(ranked)} ramps (threshold at 0 m -> at 10.8 m), the best {min(10, len(ranked))}:")
        for near, far in ranked[:10]:
            m = result.per_ramp[(near, far)]
            mark = " <- best" if (near, far) == (result.threshold, result.threshold_far) else ""
            lines.append(f"  ramp {near:<6} -> {far:<6} CD {m['cd_mean']:.4f} / {m['cd_median']:.4f}  "
                         f"MHD {m['mhd_mean']:.4f} / {m['mhd_median']:.4f}{mark}")
    if result.per_trajectory:
        lines.append("the chosen threshold on each trajectory:")
        for traj, m in result.per_trajectory.items():
            lines.append(f"  trajectory {traj} ({m['frames']} frames) CD {m['cd_mean']:.4f} / {m['cd_median']:.4f}  "
                         f"MHD {m['mhd_mean']:.4f} / {m['mhd_median']:.4f}")
    if result.written_to is not None:
        chosen = (f"{result.threshold}" if result.threshold_far is None
                  else f"{result.threshold} -> {result.threshold_far}")
        lines.append(f"wrote {result.written_field} {chosen} to {result.written_to}")
    return "\n".join(lines)
