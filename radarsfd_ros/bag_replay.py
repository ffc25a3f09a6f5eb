"""``ros2 run radarsfd_ros bag_replay BAG --out DIR``: the same library call as ``radarsfd bag-replay``.

Options and outputs: :mod:`radarsfd_core.commands.bag_replay`. ``--ros-args ...`` is ignored.
"""

from __future__ import annotations

import sys

from radarsfd_core.commands.bag_replay import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
