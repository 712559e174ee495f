# The system as separate services: simulator, reference, agent (shipped circle actor) and
# recorder, with bags written to ./bags on the host.
#   docker compose -f docker/compose.yaml up --build
# The services talk DDS over the compose network (discovery within it, domain 0);
# set ROS_DOMAIN_ID to keep several stacks apart.
x-ros: &ros
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: omni-ddpg
  environment:
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
  networks: [ros]

services:
  sim:
    <<: *ros
    command: ros2 run omni_sim sim_node --ros-args --params-file /ws/install/omni_sim/share/omni_sim/config/sim.yaml
  reference:
    <<: *ros
    command: ros2 run omni_sim reference_node --ros-args -p task:=circle
  agent:
    <<: *ros
    command: >-
      ros2 run omni_ddpg_agent agent_node --ros-args
      -p policy:=/ws/install/omni_ddpg_agent/share/omni_ddpg_agent/policies/circle_ddpg.pt
  recorder:
    <<: *ros
    command: ros2 run omni_msgs_util recorder_node --ros-args -p output:=/bags/run.mcap
    volumes:
      - ./bags:/bags

networks:
  ros: {}
