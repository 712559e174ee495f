# omni-ddpg on the official ROS 2 Jazzy image (Ubuntu 24.04): the real-ROS path.
#   docker build -f docker/Dockerfile -t omni-ddpg .
#   docker run --rm omni-ddpg                 # the closed-loop demo
#   docker run --rm -it omni-ddpg bash        # a shell with the workspace sourced
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

# The distribution's packages float with the ROS and Ubuntu archives: no versions to pin.
# python3-numpy is there already (Jazzy's message packages depend on it); named all the same,
# since the pip step below relies on it.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-venv python3-pip python3-numpy \
    && rm -rf /var/lib/apt/lists/*

# A virtualenv that sees the distribution's rclpy, message packages and numpy (system
# site-packages), with the project's pinned Python packages on top. Jazzy's message packages
# are built against the distribution's numpy 1.26, so docker/constraints-jazzy.txt pins it
# over requirements.txt and constraints.txt (drop_pins.py takes their numpy pin out), and
# pip keeps the distribution's numpy (the build stops if it did not). torch is the CPU build.
RUN python3 -m venv --system-site-packages /opt/venv
ENV PATH=/opt/venv/bin:$PATH
WORKDIR /opt/omni
COPY requirements.txt constraints.txt docker/constraints-jazzy.txt docker/drop_pins.py ./
RUN python3 drop_pins.py constraints-jazzy.txt constraints.txt > constraints-base.txt \
    && python3 drop_pins.py constraints-jazzy.txt requirements.txt > requirements-jazzy.txt \
    && pip install --no-cache-dir pip==26.3 \
    && pip install --no-cache-dir --extra-index-url https://download.pytorch.org/whl/cpu \
        torch==2.13.0+cpu -r requirements-jazzy.txt -c constraints-base.txt \
        -c constraints-jazzy.txt \
    && python3 -c "import numpy; assert numpy.__file__.startswith('/usr/lib/python3/'), \
        f'numpy {numpy.__version__} from {numpy.__file__}, not the distribution'"
# The same pins for every later pip run: rosdep's below, a user's in the container.
ENV PIP_CONSTRAINT="/opt/omni/constraints-base.txt /opt/omni/constraints-jazzy.txt"

WORKDIR /ws
COPY ros_ws/src src

# The system dependencies the package.xml files declare. The virtualenv's pip, first on
# PATH, is the one rosdep asks: it finds the pip keys (tensorboard, gymnasium,
# mcap-ros2-support) installed above; PIP_BREAK_SYSTEM_PACKAGES only answers rosdep's own
# PEP 668 check (rosdep runs on /usr/bin/python3, outside the virtualenv). python3-torch and
# python3-numba are skipped: the virtualenv holds the pinned CPU torch and numba, and the
# distribution's builds (hundreds of MB) would only be shadowed by them.
RUN apt-get update \
    && rosdep update --rosdistro jazzy \
    && PIP_BREAK_SYSTEM_PACKAGES=1 rosdep install --from-paths src --ignore-src -y \
        --rosdistro jazzy --skip-keys "python3-torch python3-numba" \
    && rm -rf /var/lib/apt/lists/*

# colcon run by the virtualenv's interpreter, not as /usr/bin/colcon (#!/usr/bin/python3):
# it runs each setup.py with its own interpreter, and setuptools writes that interpreter
# (sys.executable) into the #! line of the installed executables, which then import the
# virtualenv's torch and numba wherever `ros2 run` or a launch file starts them. Then the
# simulator's numba kernels are compiled into numba's cache, as `make` does, so that no
# container's first simulator pays the compile time.
RUN . /opt/ros/jazzy/setup.bash \
    && /opt/venv/bin/python3 /usr/bin/colcon build --symlink-install \
    && head -n 1 install/omni_sim/lib/omni_sim/sim_node | grep -qx '#!/opt/venv/bin/python3' \
    && . install/setup.bash \
    && python3 -c "import numba, torch; from rclpy.serialization import serialize_message; \
        from nav_msgs.msg import Odometry; serialize_message(Odometry())" \
    && python3 -m omni_sim.compile_kernels

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "omni_ddpg_agent", "omni-demo"]
