<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>radarsfd_ros</name>
  <version>0.1.0</version>
  <description>Single-frame mmWave radar densification (RadarSFD conditional latent diffusion) for ROS 2 Jazzy.</description>
  <maintainer email="radarsfd-maintainers@lists.radarsfd.org">RadarSFD maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every runtime dependency under its rosdep key (test/packaging/test_dependencies.py checks each
       import of the package against this list). Keys marked "rosdep/radarsfd.yaml" are defined by the
       rosdep file shipped in this repository; the others are in the default rosdep database. -->
  <!-- ROS 2 -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python, from apt -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>

  <!-- Python, from pip (rosdep/radarsfd.yaml) -->
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-diffusers-pip</exec_depend>
  <exec_depend>python3-safetensors-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-onnx-pip</exec_depend>

  <!-- Python, from pip (default rosdep database) -->
  <exec_depend>python3-onnxruntime-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
