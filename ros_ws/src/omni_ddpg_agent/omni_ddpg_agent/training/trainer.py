"""The training loop (ROS-free): DDPG or TD3 on the vectorized tracking task (``omni-train``).

A `Trainer` writes into its run folder: ``scalars.csv`` and TensorBoard events (the same
scalars), ``eval.jsonl`` (every evaluation), ``checkpoint.pt`` (atomic; all that a resume
needs), ``actor.pt`` (the best evaluated actor, for deployment), ``actor_last.pt``, each
with its ONNX file beside it (``actor.onnx``, ``actor_last.onnx``: the same actor, run with
onnxruntime and no torch; `omni_ddpg_agent.actors.onnx_export`), ``learning_curve.png``
and ``summary.json``; ``omni-train`` adds ``settings.json``. The logs are
`omni_ddpg_agent.training.run_log`'s, the checkpoint file
`omni_ddpg_agent.training.checkpoint`'s.

A trainer does not change the process it runs in: the torch thread count and the
subnormal-float mode its settings ask for (``threads``, ``flush_denormals``) are set by the
command that starts it (`configure_torch`: ``omni-train``, a sweep trial, agent_node in
mode train, ``omni-demo``).
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from omni_sim.distribution import VALIDATION_SEEDS
from omni_sim.params import SimConfig
from omni_sim.realistic.effects import (
    PLANT_VALIDATION_SEED_START,
    PlantDraw,
    draw_plant,
    read_plant_file,
)
from omni_sim.realistic.plant import realistic_config
from omni_sim.tracking import TaskConfig, TrackingVecEnv

from ..actors.onnx_export import convert
from ..actors.record import PolicyFileError
from ..actors.torch_actor import ActorPolicy, export_actor
from ..control.residual import Residual, wrap
from ..evaluation.rollout import Plant, rollout
from ..learning.ddpg import Agent, GaussianNoise, OrnsteinUhlenbeckNoise, replay_buffer
from . import checkpoint as ckpt
from .run_log import RunLog, append_eval, host, plot_learning_curve
from .settings import TrainSettings, base_gains


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite."""


def configure_torch(settings: TrainSettings) -> None:
    """Set this process's torch threads and subnormal-float mode as ``settings`` ask
    (``threads``; ``flush_denormals``: subnormals as zero, which keeps weight decay and
    Adam's second moments from slowing every matrix product tenfold). For the command that
    starts a training run; the settings are the whole process's, not the trainer's."""
    torch.set_num_threads(settings.threads)
    torch.set_flush_denormal(settings.flush_denormals)


def task_config(s: TrainSettings, evaluation: bool = False) -> TaskConfig:
    """The task of these settings (for evaluation: no start-pose noise, no domain
    randomisation). With task 'random' and ``resample`` the training task draws a new
    reference every episode (`omni_sim.distribution`); its evaluation tasks are
    `eval_tasks`'."""
    if s.resamples() and evaluation:
        raise ValueError("a resampling task is evaluated on eval_tasks' references")
    return TaskConfig(task=s.task, trajectory=s.trajectory_params(), reward=s.reward,
                      reward_weights=s.tracking_reward(), observation=s.observation,
                      episode_length=s.episode_length or None,
                      init_pose_noise=0.0 if evaluation or s.resamples() else s.init_pose_noise,
                      resample=s.resamples(),
                      randomize=s.domain_randomization and not evaluation)


def sim_config(s: TrainSettings) -> SimConfig:
    """The simulator's settings of these settings: its drive is ``s.drive`` (on a
    realistic plant, with that plant's physics step)."""
    if s.plant_file or s.plant_family:
        return realistic_config(drive_mode=s.drive)
    return SimConfig(drive_mode=s.drive)


def _family_bases(s: TrainSettings) -> tuple[str, ...]:
    return ('paper', 'plausible') if s.plant_family == 'both' else (s.plant_family,)


def training_plant(s: TrainSettings) -> PlantDraw | list[PlantDraw] | None:
    """The realistic plant of ``s.plant_file``, or ``s.plant_family``'s training draws (one
    per robot, `TrainSettings.plant_family`); None: the paper's plant."""
    if s.plant_family:
        bases = _family_bases(s)
        return [draw_plant(1000 * (s.seed + 1) + i, bases[i % len(bases)])
                for i in range(s.envs)]
    return read_plant_file(s.plant_file) if s.plant_file else None


def evaluation_plants(s: TrainSettings) -> list[PlantDraw | None]:
    """The plants `Trainer.evaluate` runs on: the validation draws of a plant family, else
    the training plant (None: the paper's)."""
    if s.plant_family:
        return [draw_plant(PLANT_VALIDATION_SEED_START + k, base)
                for k, base in enumerate(_family_bases(s))]
    plant = training_plant(s)
    return [plant]


def eval_tasks(s: TrainSettings) -> list[TaskConfig]:
    """What `Trainer.evaluate` rolls out (deterministically, nominal plant): the training
    task without start-pose noise; for a resampling 'random' task, the references of
    `omni_sim.distribution.VALIDATION_SEEDS` (800001-800005: drawn from the same
    distribution, never trained on, below the suite's 900000) each from rest on its first
    pose, for the episode length of training."""
    if not s.resamples():
        return [task_config(s, evaluation=True)]
    train = task_config(s)
    dist = train.reference_distribution()
    out = []
    for seed in VALIDATION_SEEDS:
        traj = dist.draw(seed)
        out.append(TaskConfig(task=traj.kind, trajectory=traj.params(), reward=s.reward,
                              reward_weights=s.tracking_reward(), observation=s.observation,
                              episode_length=train.length_s, start='reference'))
    return out


class Trainer:
    """The training loop; `run` trains until ``steps``, a stop criterion or the time limit.

    `run` is `open_logs`, then `step` and `periodic` until done, then `finish` and
    `close_logs`; a driver of its own (training over topics, the benchmarks) calls those
    pieces, or `explore`, `record` and `learn` where it steps the robots itself.

    :param settings: the run's settings (validated here). :param out: the run folder.
    """

    def __init__(self, settings: TrainSettings, out: Path) -> None:
        settings.validate()
        self.s, self.out = settings, out
        out.mkdir(parents=True, exist_ok=True)
        self.plant = training_plant(settings)
        self.eval_plants = evaluation_plants(settings)
        self.env = TrackingVecEnv(settings.envs, task_config(settings),
                                  sim_config=sim_config(settings), seed=settings.seed,
                                  plant=self.plant)
        # residual learning: the learner's actions are added to a base controller's
        self.residual = Residual.for_robot(
            settings.residual, settings.residual_scale, self.env.dt, self.env.action_scale,
            settings.residual_integral_zone, settings.residual_saturation,
            settings.residual_ki if settings.residual == 'pid' else None,
            settings.residual_ki_body, settings.residual_observe_integral,
            base_gains(settings.residual_base_file) if settings.residual_base_file else None,
            settings.residual_history)
        self.base_env = self.env  # the robots themselves (privileged() for the critic)
        self.env = wrap(self.env, self.residual)
        self.eval_tasks = eval_tasks(settings)
        self.eval_task = self.eval_tasks[0]
        self.agent = Agent(self.env.obs_size, 3, settings.agent_config(), seed=settings.seed)
        if settings.init_actor:
            self._start_from(settings.init_actor)
        # the critic's privileged columns follow the actor's observation in the buffer
        self.buffer = replay_buffer(settings.buffer_size, self.env.obs_size
                                    + settings.critic_extra, 3, settings.gamma,
                                    settings.n_step, seed=settings.seed + 2)
        shape = (settings.envs, 3)
        if settings.noise == 'ou':
            self.noise = OrnsteinUhlenbeckNoise(shape, settings.noise_sigma, settings.noise_theta,
                                                settings.noise_ts, seed=settings.seed + 3)
        else:
            self.noise = GaussianNoise(shape, settings.noise_sigma, seed=settings.seed + 3)
        self.rng = np.random.default_rng(settings.seed + 4)
        self.obs = self.env.reset(seed=settings.seed)
        self.global_step = 0
        self.update_debt = 0.0
        self.episodes = 0
        self.recent_returns: deque[float] = deque(maxlen=20)
        self.evals: list[dict[str, Any]] = []
        self.best_rmse = math.inf
        self.wall_before = 0.0  # wall time of earlier sessions of a resumed run, s
        self.stop_reason = ''
        self.last_losses: dict[str, float] = {}
        self._log: RunLog | None = None  # opened by open_logs
        self.on_evaluation: Callable[[dict[str, Any]], None] | None = None
        """called with each evaluation row of `periodic` (after it is logged and the stop
        criterion checked, before the checkpoint): how a sweep reports to its scheduler
        (`omni_ddpg_agent.sweep.trials`) without this module knowing of it."""
        self._begin_session()

    def _start_from(self, path: str) -> None:
        """The actor and its target take the weights of the actor file ``path``
        (`TrainSettings.init_actor`), after checking that it is this run's kind of actor."""
        policy = ActorPolicy(path)
        r, s = policy.record, self.s
        if r.members != 1:
            raise ValueError(f"{path}: an ensemble of {r.members} actors; fine-tune one seed's "
                             'actor (runs/policies/NAME-sSEED/actor.pt) and fold them again '
                             '(omni-actor ensemble)')
        mine = {'observation': s.observation, 'obs_size': self.env.obs_size,
                'hidden': tuple(s.hidden), 'drive_mode': self.env.sim.config.drive_mode,
                'control_dt': self.env.dt, 'action_scale': self.env.action_scale,
                'residual': self.residual.meta()}
        theirs = {'observation': r.observation, 'obs_size': r.obs_size, 'hidden': r.hidden,
                  'drive_mode': r.drive_mode, 'control_dt': r.control_dt,
                  'action_scale': r.action_scale, 'residual': r.residual.meta()}
        differ = [k for k in mine if not (mine[k] == theirs[k] or (
            isinstance(mine[k], float) and theirs[k] is not None
            and math.isclose(mine[k], theirs[k], rel_tol=1e-9)))]
        if differ:
            raise ValueError(f'{path} is not an actor of this run: '
                             + '; '.join(f'{k} {theirs[k]!r} there, {mine[k]!r} here'
                                         for k in differ)
                             + " (train with the settings its record gives: 'settings')")
        state = policy.actor.state_dict()
        self.agent.actor.load_state_dict(state)
        self.agent.actor_target.load_state_dict(state)

    def _begin_session(self) -> None:
        """Start this session's clock and the evaluation and checkpoint schedules from the
        current step (on construction, and again once a resume restored the state)."""
        s = self.s
        self._t0 = time.monotonic()
        self._next_eval = (self.global_step // s.eval_every + 1) * s.eval_every
        self._next_ckpt = (self.global_step // s.checkpoint_every + 1) * s.checkpoint_every
        self._sps = (self._t0, self.global_step)
        self.saved_at = (self.global_step, self.agent.updates)  # what a kill now would keep

    def status(self) -> dict[str, Any]:
        """Where the run is, and what a kill now would lose (the steps and updates since
        the last checkpoint): printed as one JSON line on SIGUSR1 (`report_on_sigusr1`)."""
        return {'step': self.global_step, 'updates': self.agent.updates,
                'checkpoint_step': self.saved_at[0], 'checkpoint_updates': self.saved_at[1],
                'unsaved_steps': self.global_step - self.saved_at[0],
                'unsaved_updates': self.agent.updates - self.saved_at[1],
                'wall_time_s': self.wall_time()}

    # --- checkpoints --------------------------------------------------------------------

    def checkpoint(self) -> None:
        """Write ``checkpoint.pt`` (`omni_ddpg_agent.training.checkpoint`), the logs flushed
        first so that they are at least as far as the checkpoint."""
        if self._log is not None and not self._log.closed:
            self._log.flush()
        ckpt.save(self.state_dict(), self.out)
        self.saved_at = (self.global_step, self.agent.updates)

    def state_dict(self) -> dict[str, Any]:
        """All that a bit-exact resume needs (what ``checkpoint.pt`` holds): the settings,
        the learner, the replay buffer, the noise, the environments, the last observation,
        the random generator, the counters, the evaluations and the wall time."""
        return {
            'settings': self.s.to_dict(),
            'agent': self.agent.state_dict(), 'buffer': self.buffer.state_dict(),
            'noise': self.noise.state_dict(),
            'env': ckpt.pack(self.env.state_dict()), 'obs': torch.from_numpy(self.obs.copy()),
            'rng': ckpt.pack(self.rng.bit_generator.state),
            'global_step': self.global_step, 'update_debt': self.update_debt,
            'episodes': self.episodes, 'recent_returns': list(self.recent_returns),
            'evals': json.dumps(self.evals), 'best_rmse': self.best_rmse,
            'wall_time': self.wall_time(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from `state_dict`'s ``state`` (of a trainer with these settings);
        PolicyFileError if its learner does not fit them."""
        try:
            self.agent.load_state_dict(state['agent'])
        except (RuntimeError, KeyError) as err:
            raise PolicyFileError(f'{self.out}/{ckpt.FILE} does not fit these settings: '
                                  f'{str(err).splitlines()[0]}') from None
        self.buffer.load_state_dict(state['buffer'])
        self.noise.load_state_dict(state['noise'])
        self.env.load_state_dict(ckpt.unpack(state['env']))
        self.obs = state['obs'].numpy().copy()
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = ckpt.unpack(state['rng'])
        self.global_step, self.update_debt = int(state['global_step']), float(state['update_debt'])
        self.episodes = int(state['episodes'])
        self.recent_returns.extend(state['recent_returns'])
        self.evals = json.loads(state['evals'])
        self.best_rmse = float(state['best_rmse'])
        self.wall_before = float(state['wall_time'])

    @classmethod
    def resume(cls, out: Path, steps: int | None = None) -> Trainer:
        """The run in ``out`` as its checkpoint left it (``steps``: a new step budget), the
        run's logs trimmed back to the checkpoint's step."""
        state = ckpt.load(out)
        settings = TrainSettings.from_dict(state['settings'])
        if steps is not None:
            settings.steps = steps
        t = cls(settings, out)
        t.load_state_dict(state)
        ckpt.trim_logs(out, t.global_step)
        t._begin_session()
        return t

    # --- evaluation ---------------------------------------------------------------------

    def evaluate(self) -> dict[str, Any]:
        """One deterministic rollout per evaluation task (`eval_tasks`), logged to
        ``eval.jsonl``; ``rmse_m`` (what the stop criterion and the best actor go by) is
        the RMSE after ``settle`` s, for a resampling task the median over the validation
        references (each metric is the median; ``rmse_per_reference_m`` lists them)."""
        controller = self.residual.controller(self.agent.act, self.env.action_scale)
        runs = [rollout(controller, task, Plant(sim_config=sim_config(self.s), realistic=plant),
                        settle=self.s.settle)['metrics']
                for plant in self.eval_plants for task in self.eval_tasks]
        m = runs[0]
        if len(runs) > 1:
            m = {k: float(np.median([r[k] for r in runs])) for k in runs[0]
                 if isinstance(runs[0][k], (int, float))}
            m['rmse_per_reference_m'] = [r['rmse_m'] for r in runs]
        row = {'step': self.global_step, 'wall_time_s': self.wall_time(), **m}
        self.evals.append(row)
        append_eval(self.out, row)
        if m['rmse_m'] < self.best_rmse:
            self.best_rmse = m['rmse_m']
            self.export(self.out / 'actor.pt', row)
        return row

    def export(self, path: Path, evaluation: dict[str, Any]) -> None:
        """The actor file ``path`` (``.pt``) and its ONNX file beside it (``.onnx``)."""
        export_actor(path, self.agent.actor, {
            'observation': self.s.observation, 'action_scale': self.env.action_scale,
            'drive_mode': self.env.sim.config.drive_mode,
            'control_dt': self.env.sim.config.control_dt, 'task': self.s.task,
            'algo': self.s.algo, 'preset': self.s.preset, 'seed': self.s.seed,
            'step': self.global_step, 'evaluation': json.dumps(evaluation),
            'settings': json.dumps(self.s.to_dict()), **self.residual.meta()})
        convert(path)

    def should_stop(self) -> bool:
        s = self.s
        if s.stop_metric == 'none' or s.stop_threshold == 0.0 or len(self.evals) < s.stop_window:
            return False
        window = self.evals[-s.stop_window:]
        if s.stop_metric == 'rmse':
            avg = float(np.mean([e['rmse_m'] for e in window]))
            return avg <= s.stop_threshold
        avg = float(np.mean([e['episode_return'] for e in window]))
        return avg >= s.stop_threshold

    def wall_time(self) -> float:
        """Training wall time, s: this session's (since the trainer was built or resumed)
        and the earlier sessions' of a resumed run."""
        return self.wall_before + (time.monotonic() - self._t0)

    # --- the pieces of the loop (also driven by the OnlineLearner, the benchmarks) ----------

    def open_logs(self, progress: bool | None = None) -> None:
        """Open the scalar logs and the progress bar (`RunLog`; ``progress`` None: as the
        settings say); `close_logs` closes them."""
        self._log = RunLog(self.out, self.s.progress if progress is None else progress,
                           self.s.steps, self.global_step)

    def close_logs(self) -> None:
        if self._log is not None:
            self._log.close()

    def log(self, tag: str, value: float) -> None:
        """One scalar at the current step (the logs must be open)."""
        if self._log is None or self._log.closed:
            raise RuntimeError('the logs are not open: call open_logs() first')
        self._log.scalar(self.global_step, self.wall_time(), tag, value)

    def explore(self, obs: np.ndarray) -> np.ndarray:
        """Uniform random actions until ``learning_starts``, then actor plus noise."""
        if self.global_step < self.s.learning_starts and not self.s.init_actor:
            return self.rng.uniform(-1.0, 1.0, size=(len(obs), 3))
        return np.clip(self.agent.act(obs) + self.noise(), -1.0, 1.0)

    def record(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
               next_obs: np.ndarray, terminated: np.ndarray, done: np.ndarray,
               episode_returns: np.ndarray | list[float] = ()) -> None:
        """Store transitions (``next_obs`` is the true next observation, also at episode
        ends; only termination stops bootstrapping) and count the steps."""
        self.buffer.add(obs, action, reward, next_obs, terminated.astype(np.float32), done)
        if done.any():
            self.noise.reset(done)
        for r in episode_returns:
            self.recent_returns.append(float(r))
            self.episodes += 1
            self.log('charts/episodic_return', float(r))
        self.global_step += len(obs)
        if self._log is not None:
            self._log.advance(len(obs))

    def owed_updates(self) -> int:
        """Count the gradient updates owed for the steps so far (and set the learning
        rates of a linear schedule for this step): how many `learn` runs now."""
        if self.global_step < self.s.learning_starts or self.buffer.size == 0:
            return 0  # (an n-step buffer holds nothing for its first n - 1 steps)
        self.update_debt += self.s.updates_per_step * self.s.envs
        if self.s.lr_schedule == 'linear':  # from the step count alone: a resume continues it
            left = max(0.0, 1.0 - self.global_step / self.s.steps)
            self.agent.actor_optimizer.lr = self.agent.config.actor_lr * left
            self.agent.critic_optimizer.lr = self.agent.config.critic_lr * left
        owed = math.floor(self.update_debt)
        self.update_debt -= owed
        return owed

    def learn(self) -> None:
        """The gradient updates owed for the steps so far; stops on a non-finite loss."""
        owed = self.owed_updates()
        for u in range(owed):
            last = u == owed - 1  # the losses of the last update are checked
            losses = self.agent.update(self.buffer.sample(self.s.batch_size), stats=last)
            if last:
                self.last_losses = losses
        self.check_losses()

    def check_losses(self) -> None:
        """TrainingDiverged if the last checked losses are not finite."""
        losses = self.last_losses
        if losses and not all(math.isfinite(v) for k, v in losses.items()
                              if k != 'actor_loss'  # NaN until the actor's first update
                              or self.agent.updates > self.s.actor_warmup
                              + self.agent.config.resolved_policy_delay):
            raise TrainingDiverged(
                f'loss became non-finite at step {self.global_step} ({losses}); the last '
                f'good checkpoint is kept in {self.out / ckpt.FILE}. Lower the '
                'learning rates or enable --grad-clip.')

    def periodic(self) -> bool:
        """Evaluation, checkpoint, stop criterion and time limit; True to stop."""
        s = self.s
        if self.global_step >= self._next_eval:
            self._next_eval += s.eval_every
            now = time.monotonic()
            sps = (self.global_step - self._sps[1]) / max(now - self._sps[0], 1e-9)
            self._sps = (now, self.global_step)
            row = self.evaluate()
            self.log('eval/rmse_m', row['rmse_m'])
            self.log('eval/final_error_m', row['final_error_m'])
            self.log('eval/episode_return', row['episode_return'])
            self.log('charts/steps_per_s', sps)
            for k, v in self.last_losses.items():
                self.log(f'losses/{k}', v)
            if self._log is not None:
                ret = np.mean(self.recent_returns) if self.recent_returns else math.nan
                # (the bar shows the step rate itself: one rate, not two)
                self._log.status(f'return {ret:.1f}  eval rmse {100 * row["rmse_m"]:.2f} cm')
            stop = self.should_stop()
            if stop:
                self.stop_reason = (f'stop criterion: windowed {s.stop_metric} passed '
                                    f'{s.stop_threshold}')
            if self.on_evaluation is not None:
                self.on_evaluation(row)
            if stop:
                return True
        if self.global_step >= self._next_ckpt:
            self._next_ckpt += s.checkpoint_every
            self.checkpoint()
        if s.max_minutes and self.wall_time() > 60.0 * s.max_minutes:
            self.stop_reason = f'time limit of {s.max_minutes} min'
            return True
        return False

    def finish(self) -> dict[str, Any]:
        """Final checkpoint, last actor, summary and learning curve."""
        self.checkpoint()
        self.export(self.out / 'actor_last.pt', self.evals[-1] if self.evals else {})
        summary = self.summary()
        (self.out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
        try:
            plot_learning_curve(self.out)
        except Exception as err:  # a plot must never lose a finished run
            print(f'warning: no learning curve: {err}', file=sys.stderr)
        return summary

    # --- the loop -----------------------------------------------------------------------

    def step(self) -> None:
        """One vector step of the robots, its transitions stored, the updates owed."""
        self.step_robots()
        self.learn()

    def step_robots(self) -> None:
        """One vector step of the robots and its transitions stored (`step` without the
        updates: a `SeedGroup` runs them for all its seeds at once)."""
        action = self.explore(self.obs)
        extra = self.s.critic_extra
        seen = np.hstack([self.obs, self.base_env.privileged()]) if extra else self.obs
        next_obs, reward, term, trunc, info = self.env.step(action)
        real_next = next_obs.copy()
        if 'final_obs' in info:
            real_next[info['done_idx']] = info['final_obs']
        if extra:
            priv = self.base_env.privileged()
            if 'final_obs' in info:
                priv[info['done_idx']] = info['final_privileged']
            real_next = np.hstack([real_next, priv])
        self.record(seen, action, reward, real_next, term, term | trunc,
                    info.get('episode_return', ()))
        self.obs = next_obs

    def run(self) -> dict[str, Any]:
        self.open_logs()
        try:
            if (self.s.init_actor or self.s.actor_zero_init) and self.global_step == 0 \
                    and not self.evals:
                self.evaluate()  # the actor it starts from: the first candidate of the best
            while self.global_step < self.s.steps:
                self.step()
                if self.periodic():
                    break
            else:
                self.stop_reason = f'{self.s.steps} steps done'
            return self.finish()
        finally:
            self.close_logs()

    def summary(self) -> dict[str, Any]:
        """``summary.json``: the run's steps, updates and wall time, its best and last
        evaluations, when it first came within 5 and 2 cm, the replay's bytes per
        transition, and the host the wall time was measured on (`run_log.host`: after a
        resume, the last session's)."""
        best = min(self.evals, key=lambda e: e['rmse_m']) if self.evals else None
        first_below = {}
        for thr in (0.05, 0.02):
            hit = next((e for e in self.evals if e['rmse_m'] <= thr), None)
            first_below[f'{thr:g}'] = None if hit is None else {
                'step': hit['step'], 'wall_time_s': hit['wall_time_s']}
        return {'task': self.s.task, 'algo': self.s.algo, 'preset': self.s.preset,
                'seed': self.s.seed, 'steps': self.global_step, 'updates': self.agent.updates,
                'wall_time_s': self.wall_time(), 'stop_reason': self.stop_reason,
                'best_eval': best, 'last_eval': self.evals[-1] if self.evals else None,
                'first_eval_below_m': first_below,
                'replay_bytes_per_transition': self.buffer.bytes_per_transition,
                'host': host()}


@contextlib.contextmanager
def report_on_sigusr1(trainer: Any) -> Iterator[None]:
    """``kill -USR1 PID`` prints ``{"omni_train_status": trainer.status()}`` on stderr
    (as ``dd`` reports on a signal), the run going on; nothing where signals cannot be
    taken (not the main thread, no SIGUSR1). ``trainer``: a `Trainer`, or anything with a
    ``status`` (a `SeedGroup`)."""
    if not hasattr(signal, 'SIGUSR1') or \
            threading.current_thread() is not threading.main_thread():
        yield
        return

    def report(_signum: int, _frame: Any) -> None:
        print(json.dumps({'omni_train_status': trainer.status()}), file=sys.stderr,
              flush=True)

    old = signal.signal(signal.SIGUSR1, report)
    try:
        yield
    finally:
        signal.signal(signal.SIGUSR1, old)
