"""The shipped Fast DDS profile for full-rate raw radar frames, and how a process takes it up.

A 1.5 MB AWR1843 frame does not fit Fast DDS's default 0.5 MB shared-memory segment, so it goes
as fragmented UDP and a best-effort subscriber loses a large share of frames at 20 Hz (docs/ros.md,
"Frame delivery"). ``config/fastdds_large_frames.xml`` gives the participant a 16 MB segment; what
counts is the PUBLISHER's participant, so the bringup launch and ``bag_player`` export it for the
processes they start. Fast DDS reads the variable when a process creates its first participant,
so it must be set before ``rclpy.init``.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

from radarsfd_core.defaults import package_share_candidates
from radarsfd_core.errors import ConfigError

__all__ = ["PROFILE_ENV_VARS", "PROFILE_NAME", "large_frames_profile", "use_profile"]

PROFILE_NAME = "fastdds_large_frames.xml"
#: Fast DDS 2.x (Jazzy) reads the first, Fast DDS 3 the second
PROFILE_ENV_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def large_frames_profile() -> Path | None:
    """The installed (or source-tree) ``config/fastdds_large_frames.xml``, or None when none is found."""
    for base in package_share_candidates():
        path = base / "config" / PROFILE_NAME
        if path.is_file():
            return path
    return None


def use_profile(path: str | os.PathLike | None, env: MutableMapping[str, str] | None = None) -> str | None:
    """Point the Fast DDS profile variables of ``env`` (default ``os.environ``) at ``path``.

    A profile the user already exported wins (returned unchanged); ``path`` None or "" sets
    nothing. Returns the profile file in effect, or None.
    """
    env = os.environ if env is None else env
    for var in PROFILE_ENV_VARS:
        if env.get(var):
            return env[var]
    if not path:
        return None
    if not Path(path).is_file():
        raise ConfigError(f"Fast DDS profile {path}: no such file")
    for var in PROFILE_ENV_VARS:
        env[var] = str(path)
    return str(path)
