"""``densify_lifecycle_node``: the densify node as a managed (lifecycle) node.

Same parameters, topics and frame path as :mod:`radarsfd_ros.densify_node` (both drive one
:class:`~radarsfd_ros.densify_node.Densifier`); the lifecycle decides when each step happens, so a
system manager can load the model ahead of time and switch the node on and off without paying
the model load again:

============  =====================================================================================
configure     reads the parameters, loads the radar config and the model, starts the worker,
              creates the (lifecycle) publishers; a bad model or config fails the transition with
              the reason in the log, and the node stays unconfigured
activate      publishers on, subscriptions created, /diagnostics timer started
deactivate    subscriptions and timer destroyed, publishers off; the model stays loaded
cleanup       publishers destroyed, model freed (back to unconfigured)
shutdown      whatever is up is taken down, from any state
============  =====================================================================================

::

    ros2 run radarsfd_ros densify_lifecycle_node
    ros2 lifecycle set /densify_node configure
    ros2 lifecycle set /densify_node activate
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from radarsfd_core.errors import RadarSFDError
from radarsfd_ros.densify_node import NODE_NAME, Densifier, spin_node

__all__ = ["DensifyLifecycleNode", "main"]


class DensifyLifecycleNode(LifecycleNode):
    """The managed densify node (module docstring); parameters are declared at construction."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        self.densifier = Densifier(self)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.densifier.load()
        except (RadarSFDError, ValueError) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.densifier.open_outputs(self.create_lifecycle_publisher)
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # enables the lifecycle publishers
        self.densifier.open_inputs()
        self.densifier.start_diagnostics()
        self.get_logger().info("active: densifying")
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.densifier.stop_diagnostics()
        self.densifier.close_inputs()
        self.get_logger().info("inactive: model kept loaded")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._take_down()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._take_down()
        return super().on_shutdown(state)

    def _take_down(self) -> None:
        self.densifier.stop_diagnostics()
        self.densifier.close_inputs()
        self.densifier.close_outputs(self.destroy_lifecycle_publisher)
        self.densifier.unload()

    def destroy_node(self) -> None:
        self._take_down()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run radarsfd_ros densify_lifecycle_node``); returns the exit status."""
    return spin_node(DensifyLifecycleNode, args)

if __name__ == "__main__":
    sys.exit(main())
