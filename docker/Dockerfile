# omni-ddpg on the official ROS 2 Jazzy image: the real-ROS path.
#   docker build -f docker/Dockerfile -t omni-ddpg .
#   docker run --rm omni-ddpg                 # the closed-loop demo
#   docker run --rm -it omni-ddpg bash        # a shell with the workspace sourced
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-venv python3-pip \
    && rm -rf /var/lib/apt/lists/*

# A virtualenv that sees the distribution's rclpy and messages, with the project's pinned
# Python packages on top (CPU torch from PyTorch's CPU index).
RUN python3 -m venv --system-site-packages /opt/venv
ENV PATH=/opt/venv/bin:$PATH
COPY requirements.txt constraints.txt /tmp/omni/
RUN pip install --no-cache-dir --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
    && grep -v '^torch==' /tmp/omni/requirements.txt > /tmp/omni/req-no-torch.txt \
    && pip install --no-cache-dir -r /tmp/omni/req-no-torch.txt

WORKDIR /ws
COPY ros_ws/src src
RUN source /opt/ros/jazzy/setup.bash && colcon build --symlink-install

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "omni_ddpg_agent", "omni-demo"]
