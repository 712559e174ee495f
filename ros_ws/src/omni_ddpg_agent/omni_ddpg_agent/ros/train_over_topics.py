"""Train over ROS topics, as the paper trained inside Simulink, and record the result
(``omni-ros-train``).

Runs the ``train`` set-up (`omni_ddpg_agent.ros.setups`: sim_node in lockstep, reference_node
and agent_node ``mode:=train``, all for ``--task``) in one process on real rclpy and DDS,
lets the agent learn for ``--steps`` steps, and writes the run folder plus
``ros_train.json``: the policy's deterministic evaluation RMSE before the first step and
after the last.

    omni-ros-train --out runs/ros-train --steps 30000 [--task point]
        [--record FILE] [--bag FILE] [--robots N [--sims processes|inprocess]]

With ``--robots N`` one trainer learns from N simulators at once, the path to spreading
simulators over machines: each ``sim_node`` in lockstep under ``/robot<i>`` in a process
of its own (``--sims processes``, the default; its ``/clock`` remapped to
``/robot<i>/clock``, as /clock is global), with, in this process, a reference_node and an
agent_node per robot whose learners share the trainer
(`omni_ddpg_agent.training.online.OnlineLearner.slot`).
DDS carries the experience: odometry in, wheel commands out.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from omni_msgs_util import topics
from omni_sim.reference_node import ReferenceNode
from omni_sim.sim_node import SimNode

from ..training.online import OnlineLearner, trainer_from_args
from ..training.trainer import configure_torch, report_on_sigusr1
from .agent_node import AgentNode
from .runner import Runner


def train_over_topics(out: Path, task: str, train_args: str, timeout: float = 3600.0,
                      resume: bool = False, bag: Path | None = None) -> dict:
    """Train ``task`` over topics into ``out``; the ``ros_train.json`` record, completed.

    :param train_args: omni-train flags besides ``--task`` (the set-up adds it).
    :param timeout: s of wall time before giving up (TimeoutError).
    :param bag: also record the topics into this MCAP file.
    """
    args = {'task': task, 'train_args': train_args, 'train_out': str(out),
            'resume': resume, 'bag': str(bag) if bag else ''}
    with Runner('train', args) as r:
        agent, sim = r.node('agent_node'), r.node('sim_node')
        t0 = time.monotonic()
        with report_on_sigusr1(agent.learner.trainer):  # kill -USR1: where it is
            done = r.spin_until(lambda: agent.training_done, timeout)
        if not done:
            raise TimeoutError(f'training over topics did not finish in {timeout} s')
        wall = time.monotonic() - t0
        record = json.loads((out / 'ros_train.json').read_text())
        record['wall_time_s'] = wall
        record['train_args'] = f'--task {task} {train_args}'
        record['simulator_ticks'] = sim.tick
        record['episodes'] = sim.episode
    (out / 'ros_train.json').write_text(json.dumps(record, indent=2) + '\n')
    return record


def sim_process(namespace: str, drive: str = 'velocity') -> subprocess.Popen:
    """A lockstep sim_node in a process of its own under ``namespace``, its /clock
    remapped into the namespace (several lockstep simulators, several clocks), on the
    drive ``drive`` (its drive_mode)."""
    return subprocess.Popen(
        [sys.executable, '-m', 'omni_sim.sim_node', '--ros-args', '-r', f'__ns:={namespace}',
         '-r', '/clock:=clock', '-p', 'lockstep:=true', '-p', f'drive_mode:={drive}'],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def train_fleet(out: Path, task: str, train_args: str, robots: int, processes: bool = True,
                timeout: float = 3600.0) -> dict:
    """Train ``task`` from ``robots`` simulators at once into ``out`` (see the module
    docstring); the ``ros_train.json`` record, completed with the wall time (from the
    nodes built to the end), the start-up (until every robot is stepping), the steps per
    second after it, and the commands each robot got."""
    if robots < 1:
        raise ValueError(f'robots must be >= 1, got {robots}')
    spaces = [f'/robot{i}' for i in range(1, robots + 1)]
    trainer = trainer_from_args(f'--task {task} {train_args}', out)
    configure_torch(trainer.s)
    learner = OnlineLearner(trainer)
    drive = trainer.s.drive  # the simulators run the trainer's drive
    procs = [sim_process(ns, drive) for ns in spaces] if processes else []
    made: list = []

    def agent(ns: str):
        def make(context):
            node = AgentNode(context=context, namespace=ns, learner=learner.slot(),
                             parameter_overrides=[Parameter('mode', value='train'),
                                                  Parameter('lockstep', value=True)])
            made.append(node)
            return node
        return make

    extra = []
    for ns in spaces:
        if not processes:
            extra.append(lambda c, ns=ns: SimNode(context=c, namespace=ns, parameter_overrides=[
                Parameter('lockstep', value=True), Parameter('drive_mode', value=drive)]))
        extra.append(lambda c, ns=ns: ReferenceNode(context=c, namespace=ns, parameter_overrides=[
            Parameter('task', value=task)]))
    try:
        with Runner(extra=extra) as r:
            t0 = time.monotonic()
            ended = lambda: learner.stopped or any(p.poll() is not None for p in procs)  # noqa: E731
            # every simulator up before the agents start: a process that comes up after
            # the first robot started stepping would otherwise feed the training little or
            # nothing (the first robot can take all of a short run's steps)
            probe = r.add(Node('fleet_probe', context=r.context))
            resets = [probe.create_client(Trigger, f'{ns}/{topics.SIM_RESET_DEFAULT}')
                      for ns in spaces]
            if not r.spin_until(lambda: ended() or all(c.service_is_ready() for c in resets),
                                timeout):
                raise TimeoutError(f'the simulators did not come up in {timeout} s')
            # and every agent's topics matched with its robot's before any agent spins: on
            # busy cores one robot's discovery can lag the other's by seconds, and the first
            # robot would take all of a short run's steps meanwhile
            agents = [agent(ns)(r.context) for ns in spaces]

            def matched() -> bool:
                return all(a.odom_input.subscription.get_publisher_count() > 0
                           and a.reference_input.subscription.get_publisher_count() > 0
                           and a.command_subscribers() > 0 for a in agents)

            if not r.spin_until(lambda: ended() or matched(), timeout):
                raise TimeoutError(f'the agents did not find their robots in {timeout} s')
            for a in agents:
                r.add(a)
            with report_on_sigusr1(trainer):
                # the rate is timed from the moment every robot is stepping
                r.spin_until(lambda: ended() or all(n.commands >= 20 for n in made), timeout)
                t_run, step_run = time.monotonic(), trainer.global_step
                done = r.spin_until(ended, timeout)
            wall = time.monotonic() - t0
            rate = (trainer.global_step - step_run) / max(time.monotonic() - t_run, 1e-9)
            dead = [p for p in procs if p.poll() is not None]
            if dead:
                raise RuntimeError('a simulator process ended: '
                                   + (dead[0].stderr.read() or '')[-500:])
            if not done:
                raise TimeoutError(f'training over topics did not finish in {timeout} s')
            commands = [n.commands for n in made]
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    record = json.loads((out / 'ros_train.json').read_text())
    record.update(wall_time_s=wall, steps_per_s=rate, start_s=t_run - t0,
                  train_args=f'--task {task} {train_args}', robots=robots,
                  simulators='separate processes' if processes else 'this process',
                  commands_per_robot=commands)
    (out / 'ros_train.json').write_text(json.dumps(record, indent=2) + '\n')
    return record
