"""Teacher targets for distilling a sampling setting (e.g. the K = 4 ensemble) into the single step.

The K-sample ensemble of a diffusion model scores better than its deterministic single step (the
ensemble's members cover walls one pass misses) but costs K times the model. Distillation trains a
student whose one pass reproduces the ensemble's *published* point set: for every training pair the
teacher densifies the radar frame with the chosen setting through :class:`FrameProcessor` (the node's
path), thresholds it with that setting's validated threshold (``PipelineConfig.threshold_for``, and its
ramp's far end, ``threshold_far_for``, recorded as ``threshold_far``), and
the resulting uint8 mask (255 = point) is written as ``OUT/<pair name>.png``.

``target="mean_bev"`` writes the teacher's soft output instead: the K-sample mean of the decoded
occupancy probability, rounded to uint8 (``round(255 * bev)``). A student of the mask learns
near-binary outputs, so its calibrated point confidence spans a narrow range; the mean BEV keeps the
teacher's graded certainty (walls all K samples agree on near 1, a wall one sample draws near 1/K).
Such a folder needs ``data.lidar_target: intensity`` (pixel / 255); ``binary`` (pixel > 0) would turn
every faint pixel into a point, and is refused.

A training config then names the folder in ``data.teacher_targets``: its *training* pairs read the
teacher's mask in place of the lidar image (the latent cache keys them apart), while validation keeps
the real lidar, so every choice is still judged against the ground truth. ``OUT/teacher.json`` records
the teacher (its weight files' sha256), the setting, the threshold and the pair source's key; a folder
from another teacher or other pairs is refused at training time, and an interrupted run resumes
(existing masks are kept).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from radarsfd_core.errors import ConfigError, DatasetError
from radarsfd_core.hashing import file_sha256

__all__ = ["TARGET_KINDS", "TEACHER_MANIFEST", "check_teacher_targets", "mean_bev_uint8",
           "teacher_fingerprint", "write_teacher_targets"]

TEACHER_MANIFEST = "teacher.json"
TARGET_KINDS = ("mask", "mean_bev")  # what each PNG holds: the published mask, or the soft mean BEV


def teacher_fingerprint(model_dir: str | Path) -> dict[str, str]:
    """sha256 of every weight / config file of a model directory (what makes its outputs)."""
    root = Path(model_dir)
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".safetensors", ".json")
                   and p.name not in ("onnx_manifest.json",) and not p.name.startswith(("test_", "demo_")))
    return {str(p.relative_to(root)): file_sha256(p) for p in files}


def write_teacher_targets(teacher_dir: str | Path, train_source: Any, out_dir: str | Path, steps: int = 1,
                          samples: int = 4, seed: int = 0, backend: str = "auto", progress: bool = True,
                          target: str = "mask", threads: int | None = None) -> dict[str, Any]:
    """Write the teacher's published mask (or, ``target="mean_bev"``, its soft mean BEV) of every pair
    of ``train_source`` (module docstring).

    ``train_source``: a :class:`radarsfd_core.training.data.PairSource` (the training pairs of a
    config, before ``data.teacher_targets`` is applied). ``threads``: the teacher's intra-op threads
    (None: the engine's default), fewer when a training run shares the cores. Returns the manifest.
    """
    from PIL import Image
    from tqdm import tqdm

    from radarsfd_core.frame_processing import FrameProcessor

    if target not in TARGET_KINDS:
        raise ConfigError(f"teacher target: expected one of {TARGET_KINDS}, got {target!r}")
    out = Path(out_dir)
    processor = FrameProcessor(teacher_dir, steps=steps, samples=samples, seed=seed, backend=backend,
                               torch_threads=threads)
    manifest = dict(teacher=str(teacher_dir), teacher_sha256=teacher_fingerprint(teacher_dir), steps=steps,
                    samples=samples, seed=seed, threshold=processor.settings.point_threshold,
                    source_key=train_source.key, pairs=len(train_source))
    if target != "mask":  # a mask folder's manifest (and so its latent-cache digest) is as it always was
        manifest["target"] = target
    elif processor.settings.point_threshold_far is not None:  # a ramp's masks are other masks
        manifest["threshold_far"] = processor.settings.point_threshold_far
    existing = out / TEACHER_MANIFEST
    if existing.is_file():
        old, wanted = read_manifest(existing), {"target": target, **manifest}
        if {k: old.get(k) for k in wanted} != wanted:
            raise DatasetError(f"{out}: holds targets of another teacher, setting, kind or pair list ({existing}); "
                               f"choose an empty folder")
    out.mkdir(parents=True, exist_ok=True)
    existing.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    todo = [i for i, ref in enumerate(train_source.refs) if not (out / f"{ref.name}.png").is_file()]
    for i in tqdm(todo, desc="teacher targets", unit="pair", disable=not progress):
        ref = train_source.refs[i]
        radar, _ = train_source.load(i)
        result = processor.densify_bev(radar)
        image = result.polar_uint8 if target == "mask" else mean_bev_uint8(result.bev)
        tmp = out / f".{ref.name}.png.tmp"
        Image.fromarray(np.ascontiguousarray(image)).save(tmp, format="PNG")
        tmp.replace(out / f"{ref.name}.png")  # a killed run never leaves half a file under the real name
    return manifest


def read_manifest(path: Path) -> dict[str, Any]:
    """A folder's ``teacher.json``; folders written before soft targets existed hold masks."""
    return {"target": "mask", **json.loads(path.read_text())}


def mean_bev_uint8(bev: np.ndarray) -> np.ndarray:
    """The teacher's mean BEV (float, about 0..1, unclamped) as a uint8 image: ``round(255 * clip(bev))``."""
    return np.round(np.clip(np.asarray(bev, dtype=np.float32), 0.0, 1.0) * 255.0).astype(np.uint8)


def check_teacher_targets(folder: str | Path, train_source: Any, lidar_target: str = "binary") -> dict[str, Any]:
    """The folder's manifest, after checking it was written for exactly ``train_source``, is complete
    and its kind of target is read the way it was written (``lidar_target``: the config's)."""
    root = Path(folder)
    manifest_path = root / TEACHER_MANIFEST
    if not manifest_path.is_file():
        raise DatasetError(f"data.teacher_targets: {root} has no {TEACHER_MANIFEST}; write it with "
                           f"`radarsfd distill-targets --teacher MODEL --config CONFIG --out {root}`")
    manifest = read_manifest(manifest_path)
    if manifest["target"] == "mean_bev" and lidar_target != "intensity":
        raise ConfigError(f"data.teacher_targets: {root} holds the teacher's soft mean BEV, which "
                          f"data.lidar_target {lidar_target!r} would binarise; set data.lidar_target: intensity")
    if manifest.get("source_key") != train_source.key:
        raise DatasetError(f"data.teacher_targets: {root} was written for other training pairs "
                           f"(key {manifest.get('source_key')} != {train_source.key}); rewrite it for this config")
    missing = [ref.name for ref in train_source.refs if not (root / f"{ref.name}.png").is_file()]
    if missing:
        raise DatasetError(f"data.teacher_targets: {len(missing)} of {len(train_source)} masks missing in {root} "
                           f"(first: {missing[0]}.png); finish them with `radarsfd distill-targets` (it resumes)")
    return manifest
