# Two commands do all set-up on a fresh Debian 12 + Python 3.11 machine: `make demo`, `make test`.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.requirements-stamp
SRC := $(shell find ros_ws/src -type f -not -path '*/__pycache__/*' -not -name '*.pyc')
INSTALL_STAMP := ros_ws/install/.build-stamp
TF2_STAMP := ros_ws/install/.tf2_msgs-stamp
VENDOR := $(shell find ros_ws/vendor -type f)
# Localhost-only discovery on a project domain, so runs never see the network or each other.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
ENV := source $(VENV)/bin/activate && source ros_ws/install/setup.bash &&

.PHONY: build demo test bench lock clean apt apt-cmake

build: $(INSTALL_STAMP)

# Debian packages the project uses when present: gcc compiles the models' C kernels (without
# it the simulator runs the same equations as Python, about 4x slower); graphviz renders the
# bond-graph drawings.
apt:
	@command -v cc >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] \
	  && (apt-get update -qq && apt-get install -y -qq gcc libc6-dev >/dev/null) \
	  || echo 'note: no C compiler (cc); the simulator runs its Python kernels'; }
	@command -v dot >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] \
	  && (apt-get update -qq && apt-get install -y -qq graphviz >/dev/null) \
	  || echo 'note: graphviz (dot) not installed; DOT files are written but not rendered'; }

# cmake and a C++ compiler build the vendored tf2_msgs interface package (below).
apt-cmake:
	@command -v cmake >/dev/null 2>&1 && command -v c++ >/dev/null 2>&1 || { \
	  command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] \
	  && (apt-get update -qq && apt-get install -y -qq cmake g++ >/dev/null) \
	  || { echo 'error: tf2_msgs must be built here and needs cmake and g++ (apt-get install cmake g++)'; false; }; }

$(STAMP): requirements.txt constraints.txt
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q -r requirements.txt
	@touch $@

# tf2_msgs (/tf, /tf_static) is not on PyPI: where no tf2_msgs is importable (the pip
# environment) ros_ws/vendor/tf2_msgs, its upstream interface definitions, is built with the
# rosidl and ament_cmake wheels into ros_ws/install (about 30 s, once). Where one is found (a
# full ROS install sourced), nothing is built and a vendored copy left in install is removed, so
# the install's own tf2_msgs is never shadowed.
$(TF2_STAMP): $(STAMP) $(VENDOR)
	@found=$$(source $(VENV)/bin/activate && python -c 'import tf2_msgs, os; \
	  print(os.path.realpath(tf2_msgs.__file__))' 2>/dev/null); \
	if [ -n "$$found" ] && [[ "$$found" != "$(CURDIR)/ros_ws/install/"* ]]; then \
	  echo "tf2_msgs found at $$found: not building the vendored copy"; \
	  rm -rf ros_ws/install/tf2_msgs ros_ws/build/tf2_msgs; \
	else \
	  $(MAKE) --no-print-directory apt-cmake && cd ros_ws && source ../$(VENV)/bin/activate \
	  && AMENT_PREFIX_PATH=$$VIRTUAL_ENV$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH} \
	  CMAKE_PREFIX_PATH=$$VIRTUAL_ENV$${CMAKE_PREFIX_PATH:+:$$CMAKE_PREFIX_PATH} \
	  colcon build --base-paths vendor/tf2_msgs --event-handlers console_cohesion- \
	  console_start_end- summary+ >/dev/null 2>&1 \
	  || { echo 'building tf2_msgs failed; see ros_ws/log/latest_build'; false; }; \
	fi
	@mkdir -p $(@D) && touch $@

$(INSTALL_STAMP): $(STAMP) $(TF2_STAMP) $(SRC)
	cd ros_ws && source ../$(VENV)/bin/activate && colcon build --event-handlers console_cohesion- \
	  console_start_end- summary+ >/dev/null 2>&1 || (echo "colcon build failed; see ros_ws/log/latest_build" && false)
	@touch $@

# The main job: the real-time node graph (simulator, trot gait node, recorder) for 10 s of trot.
DEMO := demo_$(shell date +%Y%m%d_%H%M%S)
demo: build apt
	@mkdir -p out
	$(ENV) ros_ws/install/quad_bg_sim/lib/quad_bg_sim/bringup --model quad --gait trot \
	  --duration 10 --record bags/$(DEMO) --out out/$(DEMO) > out/$(DEMO).json
	@$(ENV) python -c 'import json, sys; m = json.load(open(sys.argv[1])); \
	  print("trot: %.3f m in %g s, lateral drift %.1e m, electrical energy %.2f MJ" % ( \
	  m["distance_x_m"], m["duration_s"], m["drift_y_m"], m["energy_J"]["positive"] / 1e6))' \
	  out/$(DEMO).json
	@echo 'metrics: out/$(DEMO).json'
	@echo 'plots:   out/$(DEMO)/joint_angles.png, body_x.png, path.png'
	@echo 'bag:     bags/$(DEMO)/ (quad_msgs_tools info / play / compare read it)'

test: build apt
	$(ENV) python -m pytest -q tests ros_ws/src; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo 'no tests were collected: failing'; exit 1; fi; exit $$rc

bench: build apt
	$(ENV) python -m bench

# Re-pin every transitive dependency from a fresh environment built from requirements.txt.
lock:
	rm -rf /tmp/quad-lock && $(PYTHON) -m venv /tmp/quad-lock
	/tmp/quad-lock/bin/pip install -q $$(grep -v '^-c' requirements.txt | sed 's/#.*//' | tr '\n' ' ')
	/tmp/quad-lock/bin/pip freeze --all | grep -v '^pip==' > constraints.txt

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log out
