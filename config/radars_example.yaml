# Three radars around a small robot (a 0.4 m x 0.3 m base, radars 0.2 m above the ground), one densify_node:
#   ros2 launch radarsfd_ros bringup.launch.py radars:=$(ros2 pkg prefix radarsfd_ros)/share/radarsfd_ros/config/radars_example.yaml
# Each radar's driver publishes <namespace>/radar/adc (here /front/radar/adc, /left/radar/adc, /right/radar/adc);
# each radar's outputs come out under its namespace (/front/radarsfd/points, .../occupancy, .../scan, .../bev),
# the grid of all three as radarsfd/fused_occupancy in base_link. docs/ros.md, "Several radars".
# Numbers that are doubles are written as doubles (0.0, not 0): ROS parameters are typed.
/**:
  ros__parameters:
    radars: [front, left, right]
    front:
      namespace: front            # outputs front/radarsfd/...
      adc_topic: ""               # "" = front/radar/adc
      heatmap_topic: ""           # "" = front/radar/heatmap
      radar_config: ""            # "" = the node's radar_config (RadarHD AWR1843BOOST)
      frame_id: front_radar
      pose: [0.20, 0.0, 0.20, 0.0, 0.0, 0.0]           # x y z (m), roll pitch yaw (rad) in base_link: facing ahead
    left:
      frame_id: left_radar        # namespace left, inputs left/radar/adc and left/radar/heatmap
      pose: [0.0, 0.15, 0.20, 0.0, 0.0, 1.5708]        # on the left side, facing left (+90 deg)
    right:
      frame_id: right_radar
      pose: [0.0, -0.15, 0.20, 0.0, 0.0, -1.5708]      # on the right side, facing right (-90 deg)
    fused_frame: base_link
    fused_resolution_m: 0.05
    fused_size_m: 20.0            # 20 m x 20 m, centred on base_link
    fused_rate_hz: 0.0            # 0 = the slowest radar's frame rate
    publish_fused: true           # radarsfd/fused_occupancy
    batch_window_s: 0.01
