"""radarsfd_ros: the ROS 2 Jazzy shell around radarsfd_core.

Modules:

- :mod:`radarsfd_ros.densify_node` the ``densify_node`` executable: radar ADC frames (16SC2
  ``Image``) or radar heatmaps in, densified ``PointCloud2``, ``OccupancyGrid``, optional BEV
  ``Image`` and ``/diagnostics`` out; inference in a worker thread, latest frame wins.
- :mod:`radarsfd_ros.conversions` numpy <-> message conversions (axis orders stated there).
- :mod:`radarsfd_ros.bag_replay` the ``bag_replay`` executable: a recorded bag through the
  node's own per-frame code (:class:`radarsfd_core.frame_processing.FrameProcessor`), scored
  against the paired lidar (:mod:`radarsfd_core.eval.replay`).
- :mod:`radarsfd_ros.bag_player` the ``bag_player`` executable: publishes a bag's radar topic
  and ``/clock`` so the live node can be watched without ``ros2 bag``.

The per-frame work lives in radarsfd_core (no rclpy there); this package only maps
parameters, QoS, messages and diagnostics onto it.
"""

__all__: list[str] = []
