"""Where the shipped defaults live, and the one place every entry point finds its model directory.

The default model is looked up, in order, in ``$RADARSFD_MODEL_DIR``, the source tree's
``models/`` (editable / pip installs) and ``share/radarsfd_ros/models`` of an ament
prefix (colcon installs), so one name works however the package was installed.
:func:`resolve_model_dir` turns a user's ``--model`` / ``model_dir`` (or nothing) into a checked
directory; the node, ``radarsfd evaluate`` / ``bag-replay`` / ``export`` / ``demo`` all call it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from radarsfd_core.errors import CheckpointError

__all__ = ["DEFAULT_MODEL_NAME", "default_model_dir", "package_share_candidates", "resolve_model_dir"]

DEFAULT_MODEL_NAME = "radarsfd-cpu-fast-every-d2x4"
#: the file that marks a pipeline directory (model.pipelines.PIPELINE_CONFIG_NAME, without importing torch)
_PIPELINE_CONFIG = "pipeline_config.json"


def package_share_candidates() -> list[Path]:
    """Directories that may hold the package's installed ``share`` files, most specific first."""
    out = [Path(__file__).resolve().parents[1]]  # source tree / editable install
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            out.append(Path(prefix) / "share" / "radarsfd_ros")
    out.append(Path(sys.prefix) / "share" / "radarsfd_ros")
    return out


def default_model_dir(name: str = DEFAULT_MODEL_NAME) -> Path | None:
    """The shipped model directory, or None when no installed copy exists."""
    env = os.environ.get("RADARSFD_MODEL_DIR")
    if env:
        return Path(env)
    for base in package_share_candidates():
        cand = base / "models" / name
        if (cand / _PIPELINE_CONFIG).is_file():
            return cand
    return None


def resolve_model_dir(model: str | Path | None) -> Path:
    """The model directory to load: ``model``, else the shipped one; CheckpointError names what is missing."""
    if model is None or str(model) == "":
        found = default_model_dir()
        if found is None:
            looked = ", ".join(str(p / "models" / DEFAULT_MODEL_NAME) for p in package_share_candidates())
            raise CheckpointError(
                f"model_dir: no model directory given and no shipped model {DEFAULT_MODEL_NAME} installed "
                f"(looked in $RADARSFD_MODEL_DIR, {looked}); pass a RadarSFD pipeline directory"
            )
        model = found
    path = Path(model).expanduser()
    if not path.is_dir():
        raise CheckpointError(f"model_dir: {path} does not exist or is not a directory")
    if not (path / _PIPELINE_CONFIG).is_file():
        raise CheckpointError(f"model_dir: {path} has no {_PIPELINE_CONFIG} (not a RadarSFD pipeline directory)")
    return path
