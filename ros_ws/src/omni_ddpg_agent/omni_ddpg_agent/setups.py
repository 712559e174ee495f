"""The system's set-ups: which nodes run with which parameters. One description, two
ways to start it:

* on a ROS 2 install, the launch files (``ros2 launch omni_ddpg_agent run_policy.launch.py
  policy:=...``) build their ``Node`` actions from it;
* anywhere, ``omni-launch SETUP [name:=value ...]`` runs the same nodes in one process
  (one executor, `omni_ddpg_agent.runner`), for machines without ``ros2 launch``; so do
  ``omni-demo``, ``ros_train``, the benchmarks and the tests.

Set-ups and their arguments:

* ``train``: sim_node in lockstep, reference_node, agent_node ``mode:=train``, recorder
  (optional). Arguments: task, train_args, train_out, bag, resume.
* ``run_policy``: sim_node at 50 Hz (or in lockstep), reference_node, agent_node running
  ``policy`` (default ``general``: the shipped general tracker), recorder (optional).
  Arguments: task, trajectory (the kind's parameters, YAML, reference_node's parameter),
  policy, bag, lockstep, reset_on_start (the agent resets the simulator before its first
  command).
* ``replay``: player_node on ``bag`` (with /clock). Arguments: bag, rate.

The recorder, when there is one, is built first, so it hears the first messages.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class NodeSpec:
    """One node of a set-up: where it lives and its parameter values."""

    package: str
    executable: str
    module: str
    cls: str
    parameters: dict[str, Any]


ARGUMENTS: dict[str, dict[str, str]] = {
    'train': {'task': 'circle', 'train_args': '--steps 30000', 'train_out': 'runs/ros-train',
              'bag': '', 'resume': 'false'},
    'run_policy': {'task': 'circle', 'trajectory': '', 'policy': 'general', 'bag': '',
                   'lockstep': 'false', 'reset_on_start': 'false'},
    'replay': {'bag': '', 'rate': '1.0'},
}


def flag(name: str, value: Any) -> bool:
    """A boolean argument: a bool, or 'true'/'false' as ``ros2 launch`` gives it."""
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text not in ('true', 'false'):
        raise ValueError(f'argument {name} must be true or false, got {value!r}')
    return text == 'true'


def nodes(setup: str, args: dict[str, Any]) -> list[NodeSpec]:
    """The nodes of ``setup`` for argument values ``args`` (strings, as launch gives, or
    values), in the order they are built."""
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
    if setup != 'replay' and a['bag']:
        out.append(NodeSpec(*rec, {'output': str(a['bag'])}))
    if setup == 'train':
        agent_params = {'lockstep': True, 'mode': 'train',
                        'train_args': f"--task {a['task']} {a['train_args']}",
                        'train_out': str(a['train_out'])}
        if flag('resume', a['resume']):
            agent_params['train_resume'] = True
        out += [NodeSpec(*sim, {'lockstep': True}), NodeSpec(*ref, {'task': a['task']}),
                NodeSpec(*agent, agent_params)]
    elif setup == 'run_policy':
        lockstep = flag('lockstep', a['lockstep'])
        sim_params: dict[str, Any] = {'lockstep': True} if lockstep else {}
        if a['policy'] == 'computed-torque':  # it commands the model's inputs u
            sim_params['drive_mode'] = 'voltage'
        agent_params: dict[str, Any] = {'policy': str(a['policy'])}
        if lockstep:
            agent_params['lockstep'] = True
        if flag('reset_on_start', a['reset_on_start']):
            agent_params['reset_on_start'] = True
        ref_params = {'task': a['task']}
        if a['trajectory']:
            ref_params['trajectory'] = str(a['trajectory'])
        out += [NodeSpec(*sim, sim_params), NodeSpec(*ref, ref_params),
                NodeSpec(*agent, agent_params)]
    else:
        if not a['bag']:
            raise ValueError('replay needs bag:=PATH')
        out = [NodeSpec(*play, {'bag': str(a['bag']), 'rate': float(a['rate']),
                                'publish_clock': True})]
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
    """omni-launch SETUP [name:=value ...]: the set-up's nodes in one process, until a node
    is done (training, replay) or Ctrl-C."""
    from omni_msgs_util.node_tools import bound_middleware_memory

    from .runner import run
    bound_middleware_memory()  # before the process's first rclpy.init, as run_node does
    setup, args = parse(sys.argv[1:] if argv is None else argv)

    def started(r) -> None:
        print(f"omni-launch {setup}: {', '.join(s.executable for s in r.specs)} "
              '(Ctrl-C to stop)', flush=True)

    try:
        run(setup, args, on_start=started)
    except ValueError as err:
        print(f'omni-launch: error: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
