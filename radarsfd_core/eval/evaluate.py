"""Score densification methods with the RadarHD protocol and write the standard outputs.

Outputs of one evaluation directory (also written by ``bag_replay``)::

    metrics.json    {"frames": N, "methods": {NAME: {cd_mean, cd_median, mhd_mean, mhd_median}}, ...}
    per_frame.csv   traj,index,method,cd,mhd,n_pred,n_gt
    cdf.png         per-frame CD / MHD cumulative distributions

Frames come from a RadarHD clone (:func:`evaluate_radarhd`) or from a folder of pair files
(:func:`evaluate_pair_files`: simulated scenes, bag-derived pairs). All methods are scored on the
same frames. On the RadarHD test split those are the frames
RadarHD published predictions for (every 5th index from 40 on), so our numbers and
theirs are comparable frame for frame.

Speed: frames go through the methods in batches (a :class:`BatchPredictor`, the model, makes one
call per batch) and are scored in worker threads while the next batch is predicted. Scoring is
deterministic, so the scores do not depend on ``batch_size`` or ``workers`` (``workers=0`` scores
in the calling thread). Figures: ``docs/evaluation.md``.
"""

from __future__ import annotations

import csv
import json
import os
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, NamedTuple, Sequence, Union

import numpy as np
from PIL import Image
from tqdm import tqdm

from radarsfd_core.io.datasets.radarhd import (
    RadarHDPair,
    list_pairs,
    load_png,
    radarhd_prediction_path,
)
from radarsfd_core.errors import ConfigError, DatasetError
from radarsfd_core.io.datasets.pair_files import PairFrame, list_pair_frames, read_pair_file
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RADAR_AZ_BINS
from radarsfd_core.run_conditions import RUN_CONDITIONS_KEY
from radarsfd_core.eval.metrics import FrameScore, plot_cdf, score_polar_predictions, summarize

__all__ = [
    "BatchPredictor",
    "baseline_methods",
    "model_method",
    "EvaluationResult",
    "FrameId",
    "Predictor",
    "default_workers",
    "evaluate_pair_files",
    "evaluate_radarhd",
    "format_table",
    "parse_trajs",
    "radarhd_frames",
    "radarhd_predictor",
    "write_evaluation_outputs",
]

#: The frame a method is asked about: a RadarHD pair or a pair file's pair (both have traj, index).
Frame = Union[RadarHDPair, PairFrame]
#: A method: (frame, radar uint8 256 x 64) -> predicted polar uint8 image (256 x W).
Predictor = Callable[[Frame, np.ndarray], np.ndarray]


class BatchPredictor(NamedTuple):
    """A method that predicts a whole batch in one call (a model, so its engine sees the batch).

    ``predict(pairs, radars)``: ``radars`` uint8 ``(B, 256, 64)`` -> B polar uint8 images.
    """

    predict: Callable[[Sequence[Frame], np.ndarray], Sequence[np.ndarray]]
    #: the FrameProcessor behind ``predict``, where one is (its run conditions go into metrics.json)
    processor: Any = None


Method = Union[Predictor, BatchPredictor]


def model_method(processor: Any) -> BatchPredictor:
    """A :class:`~radarsfd_core.frame_processing.FrameProcessor` as a method: the thresholded polar image
    the node publishes, one model call per batch."""
    return BatchPredictor(lambda pairs, radars: [r.polar_uint8 for r in processor.densify_bev_batch(radars)],
                          processor=processor)


def baseline_methods() -> dict[str, Predictor]:
    """The model-free rows every comparison carries: the radar input as points, and CA-CFAR on it."""
    from radarsfd_core.radar.cfar import cfar_from_bev

    return {"radar_input": lambda pair, radar: radar, "cfar": lambda pair, radar: cfar_from_bev(radar)}
#: frames waiting to be scored per worker before prediction waits (bounds memory)
_IN_FLIGHT_PER_WORKER = 8


class FrameId(NamedTuple):
    """Names one scored frame in per_frame.csv."""

    traj: int | str
    index: int


class EvaluationResult(NamedTuple):
    """What an evaluation measured: per-method summaries and per-frame scores."""

    frames: list[FrameId]
    scores: dict[str, list[FrameScore]]
    summary: dict[str, dict[str, float]]


def radarhd_frames(
    root: str | Path, split: str = "test", trajs: Iterable[int] | None = None, every: int = 1
) -> tuple[list[RadarHDPair], bool]:
    """The frames to score, and whether RadarHD's predictions cover them.

    Where RadarHD's prediction directory exists for the split, only frames with a
    prediction are kept, so every method is scored on exactly the same frames.
    """
    pairs = list_pairs(root, split, trajs=trajs, every=every)
    pred_dir = radarhd_prediction_path(root, 0, 0).parent
    if split != "test" or not pred_dir.is_dir():
        return pairs, False
    covered = [p for p in pairs if radarhd_prediction_path(root, p.traj, p.index).is_file()]
    if not covered:
        raise DatasetError(f"{pred_dir}: no RadarHD prediction matches the selected frames")
    return covered, True


def radarhd_predictor(root: str | Path) -> Predictor:
    """RadarHD's own stored prediction for a frame."""

    def predict(pair: RadarHDPair, radar: np.ndarray) -> np.ndarray:
        return load_png(radarhd_prediction_path(root, pair.traj, pair.index), (N_RANGE, LIDAR_AZ_BINS))

    return predict


def default_workers() -> int:
    """Scoring threads by default: one per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def evaluate_radarhd(
    root: str | Path,
    methods: Mapping[str, Method],
    split: str = "test",
    trajs: Iterable[int] | None = None,
    every: int = 1,
    include_radarhd: bool = True,
    save_predictions: str | Path | None = None,
    progress: bool = True,
    batch_size: int = 8,
    workers: int | None = None,
) -> EvaluationResult:
    """Score ``methods`` (plus RadarHD's stored predictions where present) frame by frame.

    ``batch_size`` frames are predicted together; ``workers`` threads score them (None: one
    per CPU, 0: in the calling thread). Neither changes a score.
    """
    pairs, has_radarhd = radarhd_frames(root, split, trajs, every)
    all_methods: dict[str, Method] = dict(methods)
    if include_radarhd and has_radarhd:
        all_methods["radarhd"] = radarhd_predictor(root)
    return _evaluate_frames(
        pairs, all_methods,
        load_radars=lambda batch: np.stack([load_png(p.radar_path, (N_RANGE, RADAR_AZ_BINS)) for p in batch]),
        load_lidar=lambda pair: load_png(pair.lidar_path, (N_RANGE, LIDAR_AZ_BINS)),
        desc=f"evaluate {split}", save_predictions=save_predictions, progress=progress,
        batch_size=batch_size, workers=workers)


def evaluate_pair_files(
    folder: str | Path,
    methods: Mapping[str, Method],
    every: int = 1,
    save_predictions: str | Path | None = None,
    progress: bool = True,
    batch_size: int = 8,
    workers: int | None = None,
) -> EvaluationResult:
    """Score ``methods`` on every ``every``-th pair of the pair files in ``folder``
    (:mod:`radarsfd_core.io.datasets.pair_files`, e.g. ``radarsfd sim-pairs``), the same protocol."""
    frames = list_pair_frames(folder, every)  # reads and checks every file before the first model call
    files: dict[Path, tuple[np.ndarray, np.ndarray]] = {}

    def arrays(frame: PairFrame) -> tuple[np.ndarray, np.ndarray]:
        if frame.path not in files:  # a folder's pair files are small (tens of kB compressed each)
            files[frame.path] = read_pair_file(frame.path)
        return files[frame.path]

    return _evaluate_frames(
        frames, methods,
        load_radars=lambda batch: np.stack([arrays(f)[0][f.index] for f in batch]),
        load_lidar=lambda frame: arrays(frame)[1][frame.index],
        desc=f"evaluate {Path(folder).name}", save_predictions=save_predictions, progress=progress,
        batch_size=batch_size, workers=workers)


def _evaluate_frames(
    frames: Sequence[Frame],
    methods: Mapping[str, Method],
    load_radars: Callable[[Sequence[Frame]], np.ndarray],
    load_lidar: Callable[[Frame], np.ndarray],
    desc: str,
    save_predictions: str | Path | None,
    progress: bool,
    batch_size: int,
    workers: int | None,
) -> EvaluationResult:
    """The one scoring loop: batches of ``frames`` (each with ``traj`` and ``index``) through every
    method, scored against ``load_lidar(frame)`` in the scoring threads."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigError(f"batch_size: expected an integer >= 1, got {batch_size!r}")
    n_workers = default_workers() if workers is None else workers
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 0:
        raise ConfigError(f"workers: expected an integer >= 0, got {workers!r}")
    scores: dict[str, list[FrameScore]] = {name: [] for name in methods}
    save_dir = Path(save_predictions) if save_predictions else None
    if save_dir:
        for name in methods:
            (save_dir / name).mkdir(parents=True, exist_ok=True)

    def collect(frame_scores: dict[str, FrameScore]) -> None:
        for name in methods:
            scores[name].append(frame_scores[name])
        bar.update(1)

    with tqdm(total=len(frames), desc=desc, unit="frame", disable=not progress) as bar, \
            _Scorer(n_workers) as scorer:
        for start in range(0, len(frames), batch_size):
            batch = frames[start:start + batch_size]
            radars = load_radars(batch)
            preds = {name: _predict_batch(name, method, batch, radars) for name, method in methods.items()}
            for i, frame in enumerate(batch):
                frame_preds = {name: preds[name][i] for name in methods}
                if save_dir:
                    for name, pred in frame_preds.items():
                        Image.fromarray(pred).save(save_dir / name / f"{frame.traj}_{frame.index}.png")
                scorer.submit(lambda frame=frame: load_lidar(frame), frame_preds)
            for frame_scores in scorer.finished():
                collect(frame_scores)
        for frame_scores in scorer.drain():
            collect(frame_scores)
    ids = [FrameId(f.traj, f.index) for f in frames]
    return EvaluationResult(ids, scores, {name: summarize(s) for name, s in scores.items()})


def _predict_batch(name: str, method: Method, pairs: Sequence[Frame], radars: np.ndarray) -> list[np.ndarray]:
    """One method's polar uint8 predictions of a batch, checked (DatasetError naming the method)."""
    if isinstance(method, BatchPredictor):
        preds = [np.asarray(p) for p in method.predict(pairs, radars)]
        if len(preds) != len(pairs):
            raise DatasetError(f"method {name}: returned {len(preds)} predictions for a batch of {len(pairs)}")
    else:
        preds = [np.asarray(method(pair, radar)) for pair, radar in zip(pairs, radars)]
    for pred in preds:
        if pred.dtype != np.uint8 or pred.ndim != 2 or pred.shape[0] != N_RANGE:
            raise DatasetError(f"method {name}: expected a uint8 (256, W) polar image, got {pred.dtype} {pred.shape}")
    return preds


def _score_frame(load_lidar: Callable[[], np.ndarray], preds: dict[str, np.ndarray]) -> dict[str, FrameScore]:
    """Score one frame's predictions against its lidar image (runs in a scoring thread)."""
    return score_polar_predictions(preds, load_lidar())


class _Scorer:
    """Scores frames in order, in ``workers`` threads (0: in the calling thread), with a bounded queue.

    Threads, not processes: the costly parts of scoring (PNG decoding, numpy on whole images, the
    KD-tree builds and queries) release the GIL, as the model's engine does while it runs, so a
    scoring thread overlaps the next batch's inference without a process's start-up (a spawned
    process spent ~2.8 s importing numpy / scipy before its first frame) or pickling every frame's
    images across.
    """

    def __init__(self, workers: int):
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix="radarsfd-score") if workers > 0 else None
        self._pending: deque = deque()
        self._limit = max(1, workers) * _IN_FLIGHT_PER_WORKER

    def __enter__(self) -> "_Scorer":
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=exc[0] is not None)

    def submit(self, load_lidar: Callable[[], np.ndarray], preds: dict[str, np.ndarray]) -> None:
        if self._pool is None:
            self._pending.append(_score_frame(load_lidar, preds))
        else:
            self._pending.append(self._pool.submit(_score_frame, load_lidar, preds))

    def finished(self) -> Iterable[dict[str, FrameScore]]:
        """Scores of the oldest frames that are done; waits while too many are queued."""
        while self._pending:
            head = self._pending[0]
            if self._pool is not None and len(self._pending) <= self._limit and not head.done():
                return
            self._pending.popleft()
            yield head if self._pool is None else head.result()

    def drain(self) -> Iterable[dict[str, FrameScore]]:
        """All remaining scores, in submission order."""
        while self._pending:
            head = self._pending.popleft()
            yield head if self._pool is None else head.result()


def write_evaluation_outputs(
    out_dir: str | Path,
    result: EvaluationResult,
    extra: Mapping[str, object] | None = None,
    title: str = "",
    conditions: Mapping[str, object] | None = None,
) -> Path:
    """Write metrics.json, per_frame.csv and cdf.png; returns the metrics.json path.

    ``conditions``: the :func:`radarsfd_core.run_conditions.run_conditions` record of the run, stored
    under ``run_conditions`` (every writer of a metrics.json passes it)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = {"frames": len(result.frames), "methods": result.summary}
    if extra:
        metrics.update(extra)
    if conditions is not None:
        metrics[RUN_CONDITIONS_KEY] = dict(conditions)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    with open(out / "per_frame.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["traj", "index", "method", "cd", "mhd", "n_pred", "n_gt"])
        for name, scores in result.scores.items():
            for frame, s in zip(result.frames, scores):
                writer.writerow([frame.traj, frame.index, name, f"{s.cd:.6f}", f"{s.mhd:.6f}", s.n_pred, s.n_gt])
    plot_cdf(result.scores, out / "cdf.png", title=title)
    return out / "metrics.json"


def format_table(summary: Mapping[str, Mapping[str, float]], frames: int) -> str:
    """A plain-text metrics table (metres), one row per method."""
    lines = [f"{'method':<14} {'CD mean':>8} {'CD med':>8} {'MHD mean':>9} {'MHD med':>8}   ({frames} frames)"]
    for name, m in summary.items():
        lines.append(
            f"{name:<14} {m['cd_mean']:>8.3f} {m['cd_median']:>8.3f} {m['mhd_mean']:>9.3f} {m['mhd_median']:>8.3f}"
        )
    return "\n".join(lines)


def parse_trajs(text: str | None) -> Sequence[int] | None:
    """'117,132' -> [117, 132]; None stays None."""
    if not text:
        return None
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise DatasetError(f"--trajs: expected comma-separated integers, got {text!r}") from None
