"""agent_node: a tracking controller on ROS 2 topics.

Subscribes ``/odom``, ``/reference`` and ``/episode_start``; publishes ``/wheel_cmd``.
It acts only on an odometry and a reference with the same stamp (and, when the episode
start is known, a reference of that episode), so it never acts on a reference of another
time. At a fixed rate a steady-clock watchdog publishes zero wheel speeds and warns when
no such pair has arrived for ``stale_timeout`` s. In lockstep (``lockstep:=true``) each
command advances the simulator, so the watchdog is off and, with ``reset_on_start``, the
agent starts the loop by calling the simulator's reset service.

Modes (``mode``): ``infer`` (default) runs ``policy``; ``train`` learns online over the
topics with the simulator in lockstep: DDPG or TD3 with the settings of ``omni-train``
(``train_args``, the same flags), episodes ended by the task's rules and reset through
the simulator's reset service, and the same run folder (``train_out``: checkpoints,
scalars, TensorBoard, actor.pt) as ``omni-train``; ``train_resume`` continues a run.
Before the first step and at the end the policy is evaluated on the ROS-free simulator
(``ros_train.json`` in the run folder holds both).

Policies (``policy``): ``pid`` (world-frame PID with velocity feedforward,
`controllers.WorldPID`), ``computed-torque`` (`controllers.ComputedTorque`; needs the
simulator in ``drive_mode:=voltage``), or the path of an actor exported by
``omni-train`` (``actor.pt``), fed the same observation as in training.
"""

from __future__ import annotations

import json
import shlex
import time
from collections import deque
from pathlib import Path

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from omni_msgs_util import conversions as conv
from omni_msgs_util.node_tools import (
    ParameterError,
    check_no_unknown_parameters,
    declare,
    ensure,
    run_node,
)
from omni_msgs_util.pairing import StampPairer
from omni_sim.tracking import observe, step_reward
from omni_sim.trajectories import RefSample

from .controllers import ComputedTorque, WorldPID
from .policy import ActorPolicy, PolicyFileError
from .rollout import PolicyController
from .settings import build_parser, settings_from_args
from .train import Trainer, TrainingDiverged

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLASSICAL = ('pid', 'computed-torque')


class AgentNode(Node):
    """The agent node; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('agent_node', **kwargs)
        self.policy_name = declare(self, 'policy', 'pid',
                                   f'one of {CLASSICAL}, or an exported actor file')
        self.mode = declare(self, 'mode', 'infer', "'infer' or 'train'")
        ensure(self.mode in ('infer', 'train'), 'mode', "must be 'infer' or 'train'")
        train_args = declare(self, 'train_args', '', 'omni-train flags for mode train')
        train_out = declare(self, 'train_out', 'runs/ros-train', 'run folder for mode train')
        train_resume = declare(self, 'train_resume', False, 'continue the run in train_out')
        rate_hz = declare(self, 'rate_hz', 50.0, 'control rate, Hz')
        ensure(rate_hz > 0.0, 'rate_hz', 'must be positive')
        self.lockstep = declare(self, 'lockstep', False, 'the simulator runs in lockstep')
        self.stale_timeout = declare(self, 'stale_timeout', 0.2,
                                     's without a fresh odometry/reference pair before zeros')
        ensure(self.stale_timeout > 0.0, 'stale_timeout', 'must be positive')
        reset_on_start = declare(self, 'reset_on_start', False,
                                 'call the reset service once at start (always in train mode)')
        reset_service = declare(self, 'reset_service', '/sim_node/reset',
                                'the simulator reset service (std_srvs/Trigger)')
        wheel_speed_max = declare(self, 'wheel_speed_max', 40.0, 'command bound, rad/s')
        kp = declare(self, 'pid_kp', 4.0, 'PID position gain, 1/s')
        ki = declare(self, 'pid_ki', 1.0, 'PID integral gain, 1/s^2')
        kp_phi = declare(self, 'pid_kp_phi', 4.0, 'PID heading gain, 1/s')
        check_no_unknown_parameters(self, ('use_sim_time',))
        self.observation = 'error'
        self.action_scale = wheel_speed_max
        if self.policy_name == 'pid':
            self.controller = WorldPID(kp=kp, ki=ki, kp_phi=kp_phi, dt=1.0 / rate_hz,
                                       wheel_speed_max=wheel_speed_max)
        elif self.policy_name == 'computed-torque':
            self.controller = ComputedTorque()
            self.action_scale = self.controller.params.u_max
        else:
            import torch
            torch.set_num_threads(1)  # a small MLP: one thread is fastest and predictable
            try:
                actor = ActorPolicy(self.policy_name)
            except PolicyFileError as err:
                raise ParameterError(f"parameter 'policy': {err}") from None
            self.observation, self.action_scale = actor.observation, actor.action_scale
            self.controller = PolicyController(actor, actor.action_scale)
        self.prev_action = np.zeros(3)
        self.trainer: Trainer | None = None
        self.training_done = False
        if self.mode == 'train':
            ensure(self.lockstep, 'mode', 'train needs lockstep:=true (and the simulator too)')
            self._setup_training(train_args, Path(train_out), train_resume)

        self.pairer = StampPairer()
        self._odom_arrival: dict[int, int] = {}
        self.latencies_ns: deque[int] = deque(maxlen=100_000)
        self.episode_start_ns: int | None = None
        self.commands = 0
        self.stale_zeros = 0
        self.wrong_episode = 0
        self.bad_references = 0
        self.log: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self.keep_log = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_pair_steady = self._steady.now().nanoseconds
        self._stale = False

        self.cmd_pub = self.create_publisher(Float64MultiArray, 'wheel_cmd', RELIABLE)
        self.create_subscription(Header, 'episode_start', self._on_episode_start, LATCHED)
        self.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self._on_reference,
                                 RELIABLE)
        if not self.lockstep:
            self.create_timer(1.0 / rate_hz, self._watchdog, clock=self._steady)
        self._reset_client = self.create_client(Trigger, reset_service)
        # With a reset of our own, pairs before the episode it starts are not acted on.
        self._own_episode_ns: int | None = None
        self._awaiting_reset = bool(reset_on_start or self.trainer is not None)
        if self._awaiting_reset:
            self._reset_timer = self.create_timer(0.05, self._try_reset, clock=self._steady)

    # --- training over topics -------------------------------------------------------------

    def _setup_training(self, train_args: str, out: Path, resume: bool) -> None:
        try:
            if resume:
                trainer = Trainer.resume(out)
            else:
                args = build_parser('agent_node train_args', '').parse_args(
                    shlex.split(train_args))
                settings = settings_from_args(args)
                settings.envs, settings.progress, settings.out = 1, False, str(out)
                trainer = Trainer(settings, out)
                (out / 'settings.json').write_text(json.dumps(settings.to_dict(), indent=2))
        except (ValueError, SystemExit, OSError) as err:
            raise ParameterError(f"parameter 'train_args'/'train_out': {err}") from None
        self.trainer = trainer
        self.observation, self.action_scale = trainer.s.observation, trainer.env.action_scale
        self.task = trainer.env.task
        self.max_episode_steps = trainer.env.max_steps
        trainer.open_logs()
        self.before = trainer.evaluate()
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self._episode_steps = 0
        self._episode_return = 0.0
        self.get_logger().info(
            f'training {trainer.s.algo} on {trainer.s.task} over topics into {out}; '
            f'evaluation RMSE before: {100 * self.before["rmse_m"]:.2f} cm')

    def _train_step(self, state: np.ndarray, sample: RefSample, obs: np.ndarray) -> None:
        t = self.trainer
        if self._prev is not None:
            prev_obs, prev_action = self._prev
            reward, term, _ = step_reward(self.task, state[None], RefSample(
                *(a[None] for a in sample)), prev_action[None], self._prev_prev[None])
            self._episode_steps += 1
            self._episode_return += float(reward[0])
            done = bool(term[0]) or self._episode_steps >= self.max_episode_steps
            t.record(prev_obs[None], prev_action[None], reward, obs[None], term,
                     np.array([done]), [self._episode_return] if done else [])
            try:
                t.learn()
            except TrainingDiverged as err:
                self.get_logger().error(str(err))
                self._stop_training('diverged')
                return
            if t.periodic() or t.global_step >= t.s.steps:
                self._stop_training(t.stop_reason or f'{t.s.steps} steps done')
                return
            if done:
                self._prev = None
                self._request_reset()
                return
        action = t.explore(obs[None])[0]
        self._prev_prev = self.prev_action.copy() if self._prev is None else self._prev[1]
        self._prev = (obs, action)
        self.prev_action = action
        self.cmd_pub.publish(conv.wheel_command(action * self.action_scale))
        self.commands += 1

    def _stop_training(self, reason: str) -> None:
        t = self.trainer
        t.stop_reason = reason
        summary = t.finish()
        t.close_logs()
        after = t.evals[-1] if t.evals and t.evals[-1]['step'] == t.global_step \
            else t.evaluate()
        record = {'before': self.before, 'after': after, 'steps': t.global_step,
                  'stop_reason': reason, 'summary': summary}
        (t.out / 'ros_train.json').write_text(json.dumps(record, indent=2) + '\n')
        self.training_done = True
        self.get_logger().info(
            f'training stopped ({reason}) at step {t.global_step}: evaluation RMSE '
            f'{100 * self.before["rmse_m"]:.2f} cm before, {100 * after["rmse_m"]:.2f} cm after')

    def _try_reset(self) -> None:
        if self._reset_client.service_is_ready():
            self._reset_timer.cancel()
            self._request_reset()

    def _request_reset(self) -> None:
        """Call the simulator's reset; act again only from the episode it starts (its reply
        carries the episode's start stamp), so no stray command is ever in flight."""
        self._awaiting_reset = True
        self._reset_client.call_async(Trigger.Request()).add_done_callback(self._on_reset_done)

    def _on_reset_done(self, future) -> None:
        result = future.result()
        if result is None or not result.success or '=' not in result.message:
            self.get_logger().error(f'simulator reset failed: {result}')
            return
        self._own_episode_ns = int(result.message.split('=', 1)[1])
        self._awaiting_reset = False
        if self.trainer is not None:
            self._prev, self._episode_steps, self._episode_return = None, 0, 0.0
        self.prev_action = np.zeros(3)
        self.controller.reset()

    def _on_episode_start(self, msg: Header) -> None:
        self.episode_start_ns = conv.time_to_ns(msg.stamp)
        self.controller.reset()
        self.prev_action = np.zeros(3)

    def _on_odom(self, msg: Odometry) -> None:
        stamp, state = conv.odometry_state(msg)
        self._odom_arrival[stamp] = time.perf_counter_ns()
        if len(self._odom_arrival) > 64:
            self._odom_arrival.pop(next(iter(self._odom_arrival)))
        self._maybe_act(self.pairer.add_first(stamp, state))

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            ref = conv.reference_arrays(msg)
        except ValueError:
            return
        if not (np.isfinite(ref.pose).all() and np.isfinite(ref.velocity).all()
                and np.isfinite(ref.acceleration).all()):
            self.bad_references += 1
            return
        start = ref.stamp_ns - ref.time_from_start_ns
        if self.episode_start_ns is not None and start != self.episode_start_ns:
            self.wrong_episode += 1  # a reference of another episode: wait for the right one
            return
        self._maybe_act(self.pairer.add_second(ref.stamp_ns, ref))

    def _maybe_act(self, pair) -> None:
        if pair is None:
            return
        stamp, state, ref = pair
        if self._awaiting_reset or (self._own_episode_ns is not None
                                    and stamp < self._own_episode_ns):
            return
        sample = RefSample(ref.pose, ref.velocity, ref.acceleration)
        obs = observe(self.observation, state[None], RefSample(*(a[None] for a in sample)),
                      self.prev_action[None])[0]
        if self.trainer is not None:
            if not self.training_done:
                self._train_step(state, sample, obs)
            return
        cmd = np.clip(self.controller.act(obs, state, sample), -self.action_scale,
                      self.action_scale)
        self.prev_action = cmd / self.action_scale
        self.cmd_pub.publish(conv.wheel_command(cmd))
        arrived = self._odom_arrival.pop(stamp, None)
        if arrived is not None:  # odometry received -> command published, ns
            self.latencies_ns.append(time.perf_counter_ns() - arrived)
        self.commands += 1
        self._last_pair_steady = self._steady.now().nanoseconds
        self._stale = False
        if self.keep_log:
            self.log.append((stamp, state, ref.pose, cmd))

    def _watchdog(self) -> None:
        age = (self._steady.now().nanoseconds - self._last_pair_steady) * 1e-9
        if age > self.stale_timeout:
            if not self._stale:
                self.get_logger().warn(f'no odometry/reference pair for {age:.2f} s: '
                                       'commanding zero wheel speeds')
            self._stale = True
            self.cmd_pub.publish(conv.wheel_command(np.zeros(3)))
            self.stale_zeros += 1


def main(args: list[str] | None = None) -> int:
    return run_node(AgentNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
