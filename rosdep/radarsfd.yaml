# rosdep keys of radarsfd_ros that the default rosdep database (ros/rosdistro rosdep/*.yaml) lacks.
# (onnxruntime has one there: python3-onnxruntime-pip.) All are pip packages: rosdep installs them
# with the pip that is first on PATH, so run it with the project venv activated and `--as-root pip:false` (docs/install.md). Register once:
#   echo "yaml file://$PWD/rosdep/radarsfd.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-radarsfd.list
#   rosdep update
# torch: rosdep's pip installer cannot choose a package index, and PyPI's Linux torch wheel is the CUDA
# build (several GB). Install the CPU build into the venv first (pip install torch --index-url
# https://download.pytorch.org/whl/cpu); rosdep then finds torch installed and leaves it alone.
python3-torch-pip:
  debian:
    pip:
      packages: [torch]
  ubuntu:
    pip:
      packages: [torch]
python3-diffusers-pip:
  debian:
    pip:
      packages: [diffusers]
  ubuntu:
    pip:
      packages: [diffusers]
python3-safetensors-pip:
  debian:
    pip:
      packages: [safetensors]
  ubuntu:
    pip:
      packages: [safetensors]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
python3-onnx-pip:
  debian:
    pip:
      packages: [onnx]
  ubuntu:
    pip:
      packages: [onnx]
