"""Which time a radar frame is stamped with: its header stamp, or when it was received / logged.

Some drivers publish frames without a time stamp (ConnectedSystemsLab/xwr_raw_ros ``RadarFrameFull``
has its stamped variant commented out; the header reads 0). Bags pair radar and lidar by stamp and
every TF lookup downstream needs one, so an output must never carry 0. One policy, used by the bag
reader (fallback: the bag's log time) and by the node (fallback: the node clock at arrival, which
follows ``/clock`` with ``use_sim_time``):

``auto``     the header stamp when it is set (non-zero), else the receive / log time (default)
``header``   the header stamp only; a frame without one is refused (the error says which policy helps)
``receive``  always the receive / log time (a driver whose clock is not the robot's)
"""

from __future__ import annotations

from typing import Literal, NamedTuple

from radarsfd_core.errors import ConfigError

__all__ = ["STAMP_POLICIES", "Stamp", "StampError", "check_stamp_policy", "choose_stamp_ns"]

StampPolicy = Literal["auto", "header", "receive"]
STAMP_POLICIES: tuple[str, ...] = ("auto", "header", "receive")


class StampError(ConfigError):
    """A frame has no usable time stamp under the chosen policy."""


class Stamp(NamedTuple):
    """The chosen stamp and where it came from (``header`` or ``receive``)."""

    ns: int
    source: str


def check_stamp_policy(policy: str) -> str:
    """The policy itself, or ConfigError naming the valid ones."""
    if policy not in STAMP_POLICIES:
        raise ConfigError(f"stamp_source: expected one of {list(STAMP_POLICIES)}, got {policy!r}")
    return policy


def choose_stamp_ns(header_ns: int, receive_ns: int | None, policy: str = "auto") -> Stamp:
    """The stamp of one frame under ``policy``; never 0 (StampError when no usable time exists)."""
    check_stamp_policy(policy)
    header_ns, has_receive = int(header_ns), receive_ns is not None and int(receive_ns) > 0
    if policy == "receive" or (policy == "auto" and header_ns <= 0):
        if not has_receive:
            raise StampError(f"frame: no receive / log time to stamp it with (header stamp {header_ns} ns, policy {policy!r})")
        return Stamp(int(receive_ns), "receive")
    if header_ns <= 0:
        raise StampError("frame: header stamp is 0 (the driver does not stamp its frames); "
                         "use stamp_source 'auto' or 'receive' to stamp it with the receive / log time")
    return Stamp(header_ns, "header")
