"""Translate diffusers / safetensors loading failures into :class:`CheckpointError`; copy weights between layers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from radarsfd_core.errors import CheckpointError, ConfigError

if TYPE_CHECKING:
    from torch import nn

T = TypeVar("T")

#: weight files diffusers' ``save_pretrained(safe_serialization=True)`` writes
SAFE_WEIGHTS = "diffusion_pytorch_model.safetensors"


def load_diffusers_dir(cls: type[T], path: str | Path, what: str) -> T:
    """``cls.from_pretrained(path)`` from a local dir with safetensors only; errors become CheckpointError.

    ``what`` names the component in messages (``"vae"``, ``"unet"``, ...). Pickle weights
    (``.bin``) are refused: they can execute code on load.
    """
    path = Path(path)
    if not path.is_dir():
        raise CheckpointError(f"{what}: checkpoint directory {path} does not exist")
    cfg = path / "config.json"
    if not cfg.is_file():
        raise CheckpointError(f"{what}: {path} has no config.json")
    try:
        json.loads(cfg.read_text())
    except (OSError, ValueError) as err:
        raise CheckpointError(f"{what}: {cfg} is not valid JSON ({err})") from None
    if not any(path.glob("*.safetensors")):
        raise CheckpointError(f"{what}: {path} has no .safetensors weights (pickle .bin files are refused)")
    from diffusers.utils import logging as dlogging

    level = dlogging.get_verbosity()
    dlogging.set_verbosity_error()  # AutoencoderTiny warns about its own saved config keys
    try:
        model = cls.from_pretrained(  # type: ignore[attr-defined]
            str(path), use_safetensors=True, local_files_only=True, low_cpu_mem_usage=False
        )
    except CheckpointError:
        raise
    except Exception as err:  # diffusers raises OSError / ValueError / RuntimeError / SafetensorError
        msg = str(err).strip().splitlines()
        raise CheckpointError(
            f"{what}: cannot load {cls.__name__} from {path}: {type(err).__name__}: {msg[0] if msg else ''}"
        ) from None
    finally:
        dlogging.set_verbosity(level)
    _check_keys(model, path, what)
    return model


def _check_keys(model, path: Path, what: str) -> None:
    """diffusers fills missing weights with random init and only logs it: refuse that here."""
    from safetensors import safe_open

    stored: set[str] = set()
    try:
        for f in path.glob("*.safetensors"):
            with safe_open(str(f), framework="pt") as fh:
                stored.update(fh.keys())
    except Exception as err:
        raise CheckpointError(f"{what}: cannot read weights in {path}: {err}") from None
    expected = set(model.state_dict())
    missing, unexpected = sorted(expected - stored), sorted(stored - expected)
    if missing or unexpected:
        raise CheckpointError(
            f"{what}: weights in {path} do not match config.json: {len(missing)} missing "
            f"(e.g. {missing[:3]}), {len(unexpected)} unexpected (e.g. {unexpected[:3]})"
        )


def copy_layer_weights(dst: nn.Module, src: nn.Module, what: str) -> None:
    """Load ``src``'s weights into ``dst`` (a distilled part started from a vae's layers); a layer that
    does not fit is a ConfigError naming ``what`` (``"decoder"``, ``"radar encoder"``)."""
    try:
        dst.load_state_dict(src.state_dict())
    except RuntimeError as err:
        raise ConfigError(f"{what}: layer {type(src).__name__} does not fit {type(dst).__name__}: {err}") from None
