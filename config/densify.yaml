# Parameters of radarsfd_ros densify_node (ros2 run radarsfd_ros densify_node --ros-args --params-file THIS).
# Every value here is the built-in default; "runtime" ones can be changed with `ros2 param set` while the
# node runs (validated first, applied from the next frame), the others only at start-up.
# docs/ros.md lists them with ranges; `ros2 param describe /densify_node <name>` prints the same.
/**:
  ros__parameters:
    # --- start-up only ---
    radar_config: ""            # radar config file (.yaml / TI .cfg / mmWave Studio .json); "" = RadarHD AWR1843BOOST
    model_dir: ""               # RadarSFD pipeline directory; "" = the shipped model (share/radarsfd_ros/models/...)
    backend: "auto"             # auto (ONNX Runtime graphs when valid, else torch), torch or onnxruntime
    device: "cpu"               # cpu, cuda, cuda:N
    dtype: "auto"               # auto (bfloat16 only with native bf16: AMX / AVX512_BF16 / CUDA), float32 or bfloat16
    diagnostics_period_s: 1.0   # seconds between /diagnostics messages
    input_timeout_s: 2.0        # /diagnostics says STALE after this many seconds without an input frame
    input_type: "auto"          # auto: radar/adc (16SC2) + radar/iq when xwr_msgs is importable; image; xwr_iq
    stamp_source: "auto"        # auto: header stamp, else arrival time; header; receive (never 0)
    input_reliability: "auto"   # auto: what the discovered publishers offer (re-checked); reliable; best_effort
    # --- runtime ---
    steps: 0                    # DDIM steps, 0..100; 0 = the model's recommendation
    samples: 0                  # ensemble size K, 0..32; 0 = the model's (K > 1 gives a confidence spread)
    seed: 0                     # sampling seed of every frame
    torch_threads: 0            # intra-op threads of the inference thread, 0..64; 0 = torch's default
    point_threshold: -1.0       # BEV value a pixel must exceed to become a point, [0, 1); < 0 = the model's
    point_threshold_far: -1.0   # the threshold at 10.8 m of a ramp from point_threshold; < 0 = the model's
    light_threshold: 0.05       # preprocessing: keep radar cells >= this fraction of the frame maximum (RadarHD)
    occupancy_resolution_m: 0.05
    occupancy_extent_m: 10.8    # grid covers x in [0, e], y in [-e, e]
    field_of_view_deg: 140.0    # occupancy cells outside +-fov/2 are unknown (-1); 140 = what the radar sees (|az| <= 70 deg)
    publish_bev: false          # also publish radarsfd/bev (32FC1 polar 256 x 512)
    publish_scan: true          # publish radarsfd/scan (sensor_msgs/LaserScan, nearest return per bearing)
    frame_id: ""                # frame of the outputs; "" = the input's header.frame_id
    # --- several radars (start-up; docs/ros.md "Several radars, one node, one fused grid") ---
    # radars: [front, left]     # unset = one radar on radar/adc; each name has a section, e.g.
    # front:
    #   namespace: front        # topics front/radar/adc -> front/radarsfd/points ...; "" = the name
    #   adc_topic: ""           # "" = <namespace>/radar/adc
    #   heatmap_topic: ""       # "" = <namespace>/radar/heatmap
    #   radar_config: ""        # "" = radar_config above
    #   frame_id: front_radar   # "" = the input's header.frame_id
    #   pose: [0.2, 0.0, 0.2, 0.0, 0.0, 0.0]   # x y z roll pitch yaw in fused_frame; unset = from /tf_static
    batch_window_s: 0.01        # wait this long for the other radars' frames: one batched model call
    publish_fused: true         # radarsfd/fused_occupancy
    fused_frame: "base_link"
    fused_resolution_m: 0.05
    fused_size_m: 20.0          # square, centred on fused_frame's origin
    fused_rate_hz: 0.0          # 0 = the slowest radar's frame rate
