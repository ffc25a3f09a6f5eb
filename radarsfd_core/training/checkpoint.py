"""Resumable training checkpoints: safetensors tensors + one JSON state, never pickle.

    RUN_DIR/checkpoints/step_000500/
        model.safetensors       trainable modules, keys "<module>.<param>"
        ema.safetensors         EMA shadows, same keys
        optimizer.safetensors   optimizer state flattened to "state.<param index>.<name>"
        rng.safetensors         torch CPU (and CUDA) RNG states
        state.json              step, elapsed, best score, optimizer param_groups, numpy RNG, config,
                                ``sha256`` of every tensor file and ``state_sha256`` of itself
    RUN_DIR/checkpoints/latest  name of the newest complete checkpoint (written last)

Loading verifies the recorded hashes first, so a truncated file, a changed tensor byte or an
edited state.json is a :class:`CheckpointError`, never a silent load. Checkpoints written before
the hashes existed (no ``sha256`` key) still load, with a warning that they are unverified.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from radarsfd_core.errors import CheckpointError
from radarsfd_core.hashing import file_sha256

__all__ = [
    "flatten_optimizer", "latest_checkpoint", "load_checkpoint", "save_checkpoint", "tensors_sha256",
    "unflatten_optimizer",
]

log = logging.getLogger("radarsfd.train")

TENSOR_FILES = ("model.safetensors", "ema.safetensors", "optimizer.safetensors", "rng.safetensors")


def flatten_optimizer(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Optimizer state -> (tensors for safetensors, JSON-able rest)."""
    full_state = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for index, param_state in full_state["state"].items():
        for name, value in param_state.items():
            if torch.is_tensor(value):
                tensors[f"state.{index}.{name}"] = value.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(index), {})[name] = value
    return tensors, {"param_groups": full_state["param_groups"], "scalars": scalars}


def unflatten_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], rest: dict[str, Any]) -> None:
    """Inverse of :func:`flatten_optimizer`; a mismatch with ``opt``'s parameters is a CheckpointError."""
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        _, index, name = key.split(".", 2)
        state.setdefault(int(index), {})[name] = value
    for index, extra in rest.get("scalars", {}).items():
        state.setdefault(int(index), {}).update(extra)
    try:
        opt.load_state_dict({"state": state, "param_groups": rest["param_groups"]})
    except (ValueError, KeyError) as err:
        raise CheckpointError(f"optimizer state does not match the model: {err}") from None


def tensors_sha256(tensors: dict[str, torch.Tensor]) -> str:
    """sha256 over names, dtypes, shapes and bytes in key order: equal iff the tensors are equal
    (compares weights across DDP ranks, or a live model with a checkpoint, independent of file layout)."""
    digest = hashlib.sha256()
    for name in sorted(tensors):
        tensor = tensors[name].detach().cpu().contiguous()
        digest.update(f"{name}|{tensor.dtype}|{tuple(tensor.shape)}|".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def module_tensors(modules: dict[str, torch.nn.Module]) -> dict[str, torch.Tensor]:
    """``{"<module>.<param>": tensor}``: the key layout of ``model.safetensors``."""
    return {f"{name}.{key}": value.detach().cpu().contiguous()
            for name, module in modules.items() for key, value in module.state_dict().items()}


def _state_sha256(state: dict[str, Any]) -> str:
    """Hash of state.json's content without its own ``state_sha256`` (key order and spacing ignored)."""
    body = {k: v for k, v in state.items() if k != "state_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def save_checkpoint(
    run_dir: str | Path,
    step: int,
    modules: dict[str, torch.nn.Module],
    ema: dict[str, torch.Tensor] | None,
    optimizer: torch.optim.Optimizer,
    state: dict[str, Any],
    keep: int = 2,
) -> Path:
    """Write checkpoint ``step`` (a tmp dir renamed, then the ``latest`` pointer) and prune to ``keep`` newest."""
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = f"step_{step:07d}"
    tmp = root / f".{name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_file(module_tensors(modules), str(tmp / "model.safetensors"))
    if ema is not None:
        save_file({k: v.detach().cpu().contiguous() for k, v in ema.items()}, str(tmp / "ema.safetensors"))
    optimizer_tensors, optimizer_rest = flatten_optimizer(optimizer)
    save_file(optimizer_tensors, str(tmp / "optimizer.safetensors"))
    rng = {"torch_cpu": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        rng["torch_cuda"] = torch.cuda.get_rng_state()
    save_file(rng, str(tmp / "rng.safetensors"))
    np_state = np.random.get_state()
    full = dict(state, step=step, optimizer=optimizer_rest,
                numpy_rng=[np_state[0], np_state[1].tolist(), *np_state[2:]])
    full = json.loads(json.dumps(full, default=str))  # what state.json will hold, so the hash matches on load
    full["sha256"] = {f: file_sha256(tmp / f) for f in TENSOR_FILES if (tmp / f).is_file()}
    full["state_sha256"] = _state_sha256(full)
    (tmp / "state.json").write_text(json.dumps(full, indent=1))
    final = root / name
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    (root / "latest").write_text(name + "\n")
    checkpoints = sorted(p for p in root.glob("step_*") if p.is_dir())
    for old in checkpoints[:-keep] if keep > 0 else []:
        shutil.rmtree(old, ignore_errors=True)
    return final


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The checkpoint ``latest`` names; None when there is none; CheckpointError when it names a missing one
    (resuming must not quietly fall back to a fresh start)."""
    root = Path(run_dir) / "checkpoints"
    pointer = root / "latest"
    if not pointer.is_file():
        return None
    path = root / pointer.read_text().strip()
    if not path.is_dir():
        raise CheckpointError(f"{pointer} names {path.name}, which does not exist")
    return path


def verify_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read state.json and check the recorded hashes; returns the state. Unhashed (older) checkpoints pass
    with a warning."""
    path = Path(path)
    try:
        state = json.loads((path / "state.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"checkpoint {path}: cannot read state.json ({type(err).__name__}: {err})") from None
    if not isinstance(state, dict) or "step" not in state:
        raise CheckpointError(f"checkpoint {path}: state.json holds no training state")
    recorded = state.get("sha256")
    if recorded is None:
        log.warning("checkpoint %s records no sha256 (written by an older version): loading it unverified", path)
        return state
    if state.get("state_sha256") != _state_sha256(state):
        raise CheckpointError(f"checkpoint {path}: state.json was changed after it was written (state_sha256 mismatch)")
    for name in ("model.safetensors", "optimizer.safetensors", "rng.safetensors"):
        if name not in recorded:
            raise CheckpointError(f"checkpoint {path}: state.json records no sha256 for {name}")
    for name, expected in recorded.items():
        file = path / name
        if not file.is_file():
            raise CheckpointError(f"checkpoint {path}: {name} is missing")
        if file_sha256(file) != expected:
            raise CheckpointError(f"checkpoint {path}: {name} is corrupt (sha256 differs from state.json)")
    return state


def load_checkpoint(
    path: str | Path,
    modules: dict[str, torch.nn.Module],
    optimizer: torch.optim.Optimizer | None,
) -> tuple[dict[str, Any], dict[str, torch.Tensor] | None]:
    """Verify, then restore modules, optimizer and RNGs from ``path``; returns (state.json, EMA tensors or None)."""
    path = Path(path)
    state = verify_checkpoint(path)
    try:
        model = load_file(str(path / "model.safetensors"))
        ema = load_file(str(path / "ema.safetensors")) if (path / "ema.safetensors").is_file() else None
        optimizer_tensors = load_file(str(path / "optimizer.safetensors"))
        rng = load_file(str(path / "rng.safetensors"))
    except Exception as err:  # safetensors raises its own error types for truncated / malformed files
        raise CheckpointError(f"checkpoint {path}: cannot read ({type(err).__name__}: {err})") from None
    for name, module in modules.items():
        own = {k[len(name) + 1:]: v for k, v in model.items() if k.startswith(name + ".")}
        try:
            module.load_state_dict(own, strict=True)
        except RuntimeError as err:
            raise CheckpointError(f"checkpoint {path}: {name} does not match the configured model: {str(err)[:300]}") from None
    if optimizer is not None:
        unflatten_optimizer(optimizer, optimizer_tensors, state["optimizer"])
    torch.set_rng_state(rng["torch_cpu"])
    if "torch_cuda" in rng and torch.cuda.is_available():
        torch.cuda.set_rng_state(rng["torch_cuda"])
    numpy_rng = state.get("numpy_rng")
    if numpy_rng:
        np.random.set_state((numpy_rng[0], np.array(numpy_rng[1], dtype=np.uint32), *numpy_rng[2:]))
    return state, ema
