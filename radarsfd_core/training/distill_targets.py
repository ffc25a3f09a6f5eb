"""Teacher targets for distilling a sampling setting (e.g. the K = 4 ensemble) into the single step.

The K-sample ensemble of a diffusion model scores better than its deterministic single step (the
ensemble's members cover walls one pass misses) but costs K times the model. Distillation trains a
student whose one pass reproduces the ensemble's *published* point set: for every training pair the
teacher densifies the radar frame with the chosen setting through :class:`FrameProcessor` (the node's
path), thresholds it with that setting's validated threshold (``PipelineConfig.threshold_for``, and its
ramp's far end, ``threshold_far_for``, recorded as ``threshold_far``), and
the resulting uint8 mask (255 = point) is written as ``OUT/<pair name>.png``.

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

from radarsfd_core.errors import DatasetError
from radarsfd_core.hashing import file_sha256

__all__ = ["TEACHER_MANIFEST", "check_teacher_targets", "teacher_fingerprint", "write_teacher_targets"]

TEACHER_MANIFEST = "teacher.json"


def teacher_fingerprint(model_dir: str | Path) -> dict[str, str]:
    """sha256 of every weight / config file of a model directory (what makes its outputs)."""
    root = Path(model_dir)
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".safetensors", ".json")
                   and p.name not in ("onnx_manifest.json",) and not p.name.startswith(("test_", "demo_")))
    return {str(p.relative_to(root)): file_sha256(p) for p in files}


def write_teacher_targets(teacher_dir: str | Path, train_source: Any, out_dir: str | Path, steps: int = 1,
                          samples: int = 4, seed: int = 0, backend: str = "auto", progress: bool = True,
                          threads: int | None = None) -> dict[str, Any]:
    """Write the teacher's published mask of every pair of ``train_source`` (module docstring).

    ``train_source``: a :class:`radarsfd_core.training.data.PairSource` (the training pairs of a
    config, before ``data.teacher_targets`` is applied). ``threads``: the teacher's intra-op threads
    (None: the engine's default), fewer when a training run shares the cores. Returns the manifest.
    """
    from PIL import Image
    from tqdm import tqdm

    from radarsfd_core.frame_processing import FrameProcessor

    out = Path(out_dir)
    processor = FrameProcessor(teacher_dir, steps=steps, samples=samples, seed=seed, backend=backend,
                               torch_threads=threads)
    manifest = dict(teacher=str(teacher_dir), teacher_sha256=teacher_fingerprint(teacher_dir), steps=steps,
                    samples=samples, seed=seed, threshold=processor.settings.point_threshold,
                    source_key=train_source.key, pairs=len(train_source))
    if processor.settings.point_threshold_far is not None:  # a ramp's masks are other masks
        manifest["threshold_far"] = processor.settings.point_threshold_far
    existing = out / TEACHER_MANIFEST
    if existing.is_file():
        old = json.loads(existing.read_text())
        if "target" in old or {k: old.get(k) for k in manifest} != manifest:
            raise DatasetError(f"{out}: holds targets of another teacher, setting, kind or pair list ({existing}); "
                               f"choose an empty folder")
    out.mkdir(parents=True, exist_ok=True)
    existing.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    todo = [i for i, ref in enumerate(train_source.refs) if not (out / f"{ref.name}.png").is_file()]
    for i in tqdm(todo, desc="teacher targets", unit="pair", disable=not progress):
        ref = train_source.refs[i]
        radar, _ = train_source.load(i)
        result = processor.densify_bev(radar)
        tmp = out / f".{ref.name}.png.tmp"
        Image.fromarray(np.ascontiguousarray(result.polar_uint8)).save(tmp, format="PNG")
        tmp.replace(out / f"{ref.name}.png")  # a killed run never leaves half a file under the real name
    return manifest


def check_teacher_targets(folder: str | Path, train_source: Any) -> dict[str, Any]:
    """The folder's manifest, after checking it holds masks written for exactly ``train_source`` and
    is complete."""
    root = Path(folder)
    manifest_path = root / TEACHER_MANIFEST
    if not manifest_path.is_file():
        raise DatasetError(f"data.teacher_targets: {root} has no {TEACHER_MANIFEST}; write it with "
                           f"`radarsfd distill-targets --teacher MODEL --config CONFIG --out {root}`")
    manifest = json.loads(manifest_path.read_text())
    if manifest.get("target", "mask") != "mask":  # folders of soft mean-BEV targets, no longer written or read
        raise DatasetError(f"data.teacher_targets: {root} holds {manifest['target']!r} targets, not the teacher's "
                           f"masks; rewrite it with `radarsfd distill-targets`")
    if manifest.get("source_key") != train_source.key:
        raise DatasetError(f"data.teacher_targets: {root} was written for other training pairs "
                           f"(key {manifest.get('source_key')} != {train_source.key}); rewrite it for this config")
    missing = [ref.name for ref in train_source.refs if not (root / f"{ref.name}.png").is_file()]
    if missing:
        raise DatasetError(f"data.teacher_targets: {len(missing)} of {len(train_source)} masks missing in {root} "
                           f"(first: {missing[0]}.png); finish them with `radarsfd distill-targets` (it resumes)")
    return manifest
