# Two commands on a fresh Debian/Ubuntu machine with Python 3.11:
#   make demo   create .venv, install everything, run the main job: the shipped model on the shipped real sample
#   make test   create .venv if needed, run the whole test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_OUT ?= out/demo
# Where ROS 2's Python runtime comes from: pypi (wheels of requirements-ros-pypi.txt, machines without
# ROS) or apt (an apt Jazzy under /opt/ros/jazzy, sourced: the venv sees it through
# --system-site-packages and no ros-jazzy-* wheel is installed over it). docs/install.md.
ROS ?= pypi
# torch's CPU build (PyPI's Linux wheel is the multi-GB CUDA one): a copy pip finds without an index
# (find-links, as on the development machine) is used first, else the PyTorch CPU index.
# For CUDA: make install TORCH=torch==2.13.0 TORCH_INDEX=https://pypi.org/simple
TORCH ?= torch==2.13.0+cpu
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu

ifeq ($(ROS),apt)
VENV_FLAGS := --system-site-packages
ROS_REQUIREMENTS :=
else ifeq ($(ROS),pypi)
VENV_FLAGS :=
ROS_REQUIREMENTS := -r requirements-ros-pypi.txt
else
$(error ROS must be pypi or apt, got '$(ROS)')
endif

.PHONY: demo test install install-slim clean-demo

install: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt requirements-ros-pypi.txt setup.py setup.cfg
ifeq ($(ROS),apt)
	@$(PYTHON) -c "import rclpy" 2>/dev/null || { echo "ROS=apt: $(PYTHON) cannot import rclpy; run 'source /opt/ros/jazzy/setup.bash' first" >&2; exit 1; }
endif
	$(PYTHON) -m venv $(VENV_FLAGS) $(VENV)
	$(BIN)/pip install -q --upgrade "pip>=24"
	$(BIN)/pip install -q --no-deps --no-index "$(TORCH)" 2>/dev/null || $(BIN)/pip install -q --index-url $(TORCH_INDEX) "$(TORCH)"
	$(BIN)/pip install -q $(ROS_REQUIREMENTS) -r requirements-dev.txt
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	rm -rf $(DEMO_OUT)
	$(BIN)/radarsfd demo --out $(DEMO_OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q -rs --durations=15 test  # -rs: every skip prints its reason; the 15 slowest tests are listed

clean-demo:
	rm -rf $(DEMO_OUT)

# The slim install of a robot computer: the node and evaluate / bag-replay / demo on the model's ONNX
# graphs, no torch or diffusers (requirements-inference.txt; docs/install.md, "Slim install").
SLIM_VENV ?= .venv-slim
SLIM_STAMP := $(SLIM_VENV)/.installed

install-slim: $(SLIM_STAMP)

$(SLIM_STAMP): requirements-inference.txt requirements-ros-pypi.txt setup.py setup.cfg
ifeq ($(ROS),apt)
	@$(PYTHON) -c "import rclpy" 2>/dev/null || { echo "ROS=apt: $(PYTHON) cannot import rclpy; run 'source /opt/ros/jazzy/setup.bash' first" >&2; exit 1; }
endif
	$(PYTHON) -m venv $(VENV_FLAGS) $(SLIM_VENV)
	$(SLIM_VENV)/bin/pip install -q --upgrade "pip>=24"
	$(SLIM_VENV)/bin/pip install -q $(ROS_REQUIREMENTS) -r requirements-inference.txt
	$(SLIM_VENV)/bin/pip install -q setuptools wheel  # to build the editable install (--no-build-isolation)
	$(SLIM_VENV)/bin/pip install -q --no-deps --no-build-isolation -e .
	touch $(SLIM_STAMP)
