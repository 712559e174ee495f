"""The system's set-ups: which nodes run with which parameters. One description, two
ways to start it:

* on a ROS 2 install, the launch files (``ros2 launch omni_ddpg_agent run_policy.launch.py
  policy:=...``) build their ``Node`` actions from it;
* anywhere, ``omni-launch SETUP [name:=value ...]`` runs the same nodes in one process
  (one executor), for machines without ``ros2 launch``.

Set-ups and their arguments:

* ``train``: sim_node in lockstep, reference_node, agent_node ``mode:=train``, recorder
  (optional). Arguments: task, train_args, train_out, bag.
* ``run_policy``: sim_node at 50 Hz, reference_node, agent_node running ``policy``,
  recorder (optional). Arguments: task, policy, bag.
* ``replay``: player_node on ``bag`` (with /clock). Arguments: bag, rate.
"""

from __future__ import annotations

import importlib
import sys
import time
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class NodeSpec:
    package: str
    executable: str
    module: str
    cls: str
    parameters: dict[str, Any]


ARGUMENTS: dict[str, dict[str, str]] = {
    'train': {'task': 'circle', 'train_args': '--steps 30000', 'train_out': 'runs/ros-train',
              'bag': ''},
    'run_policy': {'task': 'circle', 'policy': 'pid', 'bag': ''},
    'replay': {'bag': '', 'rate': '1.0'},
}


def nodes(setup: str, args: dict[str, str]) -> list[NodeSpec]:
    """The nodes of ``setup`` for argument values ``args`` (strings, as launch gives)."""
    if setup not in ARGUMENTS:
        raise ValueError(f'unknown set-up {setup!r}; known: {sorted(ARGUMENTS)}')
    unknown = set(args) - set(ARGUMENTS[setup])
    if unknown:
        raise ValueError(f'unknown argument(s) {sorted(unknown)} for {setup}; known: '
                         f'{sorted(ARGUMENTS[setup])}')
    a = {**ARGUMENTS[setup], **args}
    sim = ('omni_sim', 'sim_node', 'omni_sim.sim_node', 'SimNode')
    ref = ('omni_sim', 'reference_node', 'omni_sim.reference_node', 'ReferenceNode')
    agent = ('omni_ddpg_agent', 'agent_node', 'omni_ddpg_agent.agent_node', 'AgentNode')
    rec = ('omni_msgs_util', 'recorder_node', 'omni_msgs_util.recorder_node', 'RecorderNode')
    play = ('omni_msgs_util', 'player_node', 'omni_msgs_util.player_node', 'PlayerNode')
    out: list[NodeSpec] = []
    if setup == 'train':
        out = [NodeSpec(*sim, {'lockstep': True}), NodeSpec(*ref, {'task': a['task']}),
               NodeSpec(*agent, {'lockstep': True, 'mode': 'train',
                                 'train_args': f"--task {a['task']} {a['train_args']}",
                                 'train_out': a['train_out']})]
    elif setup == 'run_policy':
        sim_params: dict[str, Any] = {}
        if a['policy'] == 'computed-torque':
            sim_params['drive_mode'] = 'voltage'
        out = [NodeSpec(*sim, sim_params), NodeSpec(*ref, {'task': a['task']}),
               NodeSpec(*agent, {'policy': a['policy']})]
    else:
        if not a['bag']:
            raise ValueError('replay needs bag:=PATH')
        out = [NodeSpec(*play, {'bag': a['bag'], 'rate': float(a['rate']),
                                'publish_clock': True})]
    if setup != 'replay' and a.get('bag'):
        out.append(NodeSpec(*rec, {'output': a['bag']}))
    return out


def launch_description(setup: str):
    """The ``LaunchDescription`` of ``setup`` for ``ros2 launch`` (imports launch lazily:
    plain machines have no launch package)."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def make_nodes(context):
        args = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS[setup]}
        return [Node(package=s.package, executable=s.executable, parameters=[s.parameters],
                     output='screen') for s in nodes(setup, args)]

    return LaunchDescription(
        [DeclareLaunchArgument(k, default_value=v) for k, v in ARGUMENTS[setup].items()]
        + [OpaqueFunction(function=make_nodes)])


def parse(argv: list[str]) -> tuple[str, dict[str, str]]:
    if not argv or argv[0] in ('-h', '--help'):
        raise SystemExit(__doc__)
    setup, args = argv[0], {}
    for item in argv[1:]:
        if ':=' not in item:
            raise SystemExit(f'arguments are name:=value, got {item!r}')
        k, v = item.split(':=', 1)
        args[k] = v
    return setup, args


def main(argv: list[str] | None = None) -> int:
    """omni-launch SETUP [name:=value ...]: the set-up's nodes in one process."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter
    setup, args = parse(sys.argv[1:] if argv is None else argv)
    try:
        specs = nodes(setup, args)
    except ValueError as err:
        print(f'omni-launch: error: {err}', file=sys.stderr)
        return 2
    rclpy.init()
    created = []
    try:
        for spec in specs:
            cls = getattr(importlib.import_module(spec.module), spec.cls)
            try:
                created.append(cls(parameter_overrides=[
                    Parameter(k, value=v) for k, v in spec.parameters.items()]))
            except ValueError as err:
                print(f'omni-launch: {spec.executable}: {err}', file=sys.stderr)
                return 2
        ex = SingleThreadedExecutor()
        for n in created:
            ex.add_node(n)
        print(f"omni-launch {setup}: {', '.join(s.executable for s in specs)} "
              '(Ctrl-C to stop)', flush=True)
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
            if any(getattr(n, 'training_done', False) or getattr(n, 'done', False)
                   for n in created):
                time.sleep(0.2)
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in reversed(created):
            n.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
