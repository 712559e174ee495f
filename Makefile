# Set-up and everyday commands. `make demo` and `make test` create and reuse .venv.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PKGS := ros_ws/src/omni_msgs_util ros_ws/src/omni_sim ros_ws/src/omni_ddpg_agent \
	ros_ws/src/omni_description ros_ws/src/omni_bringup
PKG_FILES := $(foreach p,$(PKGS),$(p)/setup.py $(p)/setup.cfg $(p)/package.xml)

# DDS stays on loopback: nothing these targets start talks beyond this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# The ament index of the plain-machine install lives in the virtualenv.
export AMENT_PREFIX_PATH := $(abspath $(VENV))$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all demo test test-slow test-numpy1 bench soak lint colcon lock clean help
all: test

help:
	@echo 'make demo       run the closed loop (simulator, reference, controller) and print a table'
	@echo 'make test       the test suite (about 5 minutes on 2 cores, two pytest workers)'
	@echo 'make test-slow  the long runs left out of make test (about 20 minutes: floods, five-kill'
	@echo '                fault loops, every bench smoke, Ray sweeps, the studies, the long ROS runs)'
	@echo 'make test-numpy1  a second virtualenv with the pins of the Docker image (numpy 1.26.4,'
	@echo '                docker/constraints-jazzy.txt) and the core, node, bag and colcon tests in it'
	@echo '                (about 4 minutes, plus a few to create .venv-np126 the first time)'
	@echo 'make bench      every benchmark; results in bench/results/'
	@echo 'make soak       the full system for 10 minutes, then sim, reference, agent and recorder'
	@echo '                nodes each under a 10-minute hostile flood (about 55 minutes;'
	@echo '                bench/results/soak.json, bench/results/flood.soak-*.json)'
	@echo 'make colcon     build the workspace with colcon into ros_ws/install'
	@echo 'make lint       ruff'

$(VENV)/.deps: requirements.txt requirements-ros.txt requirements-dev.txt requirements-bench.txt \
		requirements-scale.txt constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip==26.3 setuptools==79.0.1 wheel
	$(PY) -m pip install -q -r requirements-bench.txt -r requirements-scale.txt -c constraints.txt
	touch $@

# tf2_msgs has no wheel: its interfaces are generated and compiled with the rosidl wheels
# (setup/build_tf2_msgs.sh, about half a minute), so that nodes can publish /tf.
TF2_MSGS_FILES := setup/build_tf2_msgs.sh $(wildcard setup/tf2_msgs/*.txt setup/tf2_msgs/*.xml \
	setup/tf2_msgs/msg/* setup/tf2_msgs/srv/* setup/tf2_msgs/action/*)

$(VENV)/.tf2_msgs: $(VENV)/.deps $(TF2_MSGS_FILES)
	bash setup/build_tf2_msgs.sh $(VENV)
	touch $@

$(VENV)/.installed: $(VENV)/.deps $(VENV)/.tf2_msgs $(PKG_FILES) setup/ament_index.py
	$(PY) -m pip install -q --no-deps --no-build-isolation $(foreach p,$(PKGS),-e $(p))
	$(PY) setup/ament_index.py $(VENV) $(PKGS)
	$(PY) -m omni_sim.compile_kernels  # numba's cache, once: no first run pays ~25 s for it
	touch $@

# The real-ROS path's pins (docker/constraints-jazzy.txt: the distribution's numpy 1.26) over
# the same requirements and constraints, in a virtualenv of their own; the tests that cover
# physics, the environment, the agents' updates, nodes, bags and the colcon build run in it.
NP1 := .venv-np126
NP1_TESTS := tests/unit/test_physics.py tests/unit/test_env.py tests/unit/test_ddpg.py tests/ros/test_agent.py \
	tests/ros/test_nodes.py tests/ros/test_reference_node.py tests/ros/test_conversions.py tests/ros/test_bags.py \
	tests/ros/test_bag_conformance.py tests/ros/test_recorder_player.py tests/unit/test_train.py \
	tests/unit/test_trajectories.py tests/system/test_packaging.py tests/system/test_docker.py

$(NP1)/.installed: requirements.txt requirements-ros.txt requirements-dev.txt constraints.txt \
		docker/constraints-jazzy.txt docker/drop_pins.py $(PKG_FILES) setup/ament_index.py
	test -x $(NP1)/bin/python || $(PYTHON) -m venv $(NP1)
	$(NP1)/bin/python -m pip install -q --upgrade pip==26.3 setuptools==79.0.1 wheel
	$(NP1)/bin/python docker/drop_pins.py docker/constraints-jazzy.txt requirements-dev.txt \
		> $(NP1)/requirements.txt
	$(NP1)/bin/python docker/drop_pins.py docker/constraints-jazzy.txt constraints.txt \
		> $(NP1)/constraints.txt
	$(NP1)/bin/python -m pip install -q -r $(NP1)/requirements.txt -c $(NP1)/constraints.txt \
		-c docker/constraints-jazzy.txt
	$(NP1)/bin/python -m pip install -q --no-deps --no-build-isolation $(foreach p,$(PKGS),-e $(p))
	$(NP1)/bin/python setup/ament_index.py $(NP1) $(PKGS)
	touch $@

test-numpy1: $(NP1)/.installed
	$(NP1)/bin/python -c 'import numpy, sys; pins = open("docker/constraints-jazzy.txt").read(); \
		sys.exit(None if f"\nnumpy=={numpy.__version__}\n" in pins else f"numpy {numpy.__version__}")'
	AMENT_PREFIX_PATH=$(abspath $(NP1)) $(NP1)/bin/python -m pytest -q -m 'not slow and not study' \
		$(NP1_TESTS)

demo: $(VENV)/.installed
	$(VENV)/bin/omni-demo $(DEMO_ARGS)

# Two pytest workers (one per core; each its own ROS domain, tests/conftest.py), the tests of
# one file on one worker (their module fixtures built once).
PYTEST_JOBS ?= 2
PYTEST := $(PY) -m pytest -q -n $(PYTEST_JOBS) --dist loadfile

test: $(VENV)/.installed
	$(PYTEST) -m 'not slow and not study' --durations=20 tests

test-slow: $(VENV)/.installed
	$(PYTEST) -m 'slow or study' --durations=20 tests

bench: $(VENV)/.installed
	$(PY) bench/run_all.py

soak: $(VENV)/.installed
	$(PY) bench/soak.py --minutes 10
	for target in sim reference agent recorder; do \
		$(PY) bench/flood.py --target $$target --seconds 600 --label soak-$$target || exit 1; done

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .

colcon: $(VENV)/.installed
	cd ros_ws && ../$(VENV)/bin/colcon build --symlink-install

lock: $(VENV)/.deps
	$(PY) -m pip freeze --exclude-editable | sed 's/^torch==\(.*\)+cpu/torch==\1/' | grep -v '^tf2_msgs==' \
	  | { echo "# Exact versions of every package the project installs (pip -c); regenerate with 'make lock'."; cat; } > constraints.txt

clean:
	rm -rf $(VENV) $(NP1) ros_ws/build ros_ws/install ros_ws/log .pytest_cache .hypothesis
