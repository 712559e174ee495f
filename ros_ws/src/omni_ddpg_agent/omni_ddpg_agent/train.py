"""omni-train: DDPG or TD3 on the vectorized tracking task, no ROS in the loop.

    omni-train --task circle --algo ddpg --seed 0 --out runs/circle

writes into the run folder: ``settings.json``, ``scalars.csv`` and TensorBoard events
(the same scalars), ``eval.jsonl`` (every evaluation), ``checkpoint.pt`` (atomic; all
that a resume needs), ``actor.pt`` (the best evaluated actor, for deployment),
``actor_last.pt``, each with its ONNX file beside it (``actor.onnx``, ``actor_last.onnx``:
the same actor, run with onnxruntime and no torch; `omni_ddpg_agent.onnx_export`),
``learning_curve.png`` and ``summary.json``.

This module holds the loop (`Trainer`) and the command line; the logs are
`omni_ddpg_agent.run_log`'s, the checkpoint and resume `omni_ddpg_agent.checkpoint`'s.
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
from omni_sim.tracking import TaskConfig, TrackingVecEnv

from . import checkpoint as ckpt
from .ddpg import Agent, GaussianNoise, OrnsteinUhlenbeckNoise, ReplayBuffer
from .onnx_export import convert
from .policy import PolicyFileError, export_actor
from .residual import Residual, wrap
from .rollout import Plant, rollout
from .run_log import RunLog, append_eval, plot_learning_curve
from .settings import TrainSettings, build_parser, settings_from_args


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite."""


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
    """The simulator's settings of these settings: its drive is ``s.drive``."""
    return SimConfig(drive_mode=s.drive)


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
        torch.set_num_threads(settings.threads)
        torch.set_flush_denormal(settings.flush_denormals)
        self.env = TrackingVecEnv(settings.envs, task_config(settings),
                                  sim_config=sim_config(settings), seed=settings.seed)
        # residual learning: the learner's actions are added to a base controller's
        self.residual = Residual.for_robot(
            settings.residual, settings.residual_scale, self.env.dt, self.env.action_scale,
            settings.residual_integral_zone, settings.residual_saturation,
            settings.residual_ki if settings.residual == 'pid' else None,
            settings.residual_ki_body, settings.residual_observe_integral)
        self.env = wrap(self.env, self.residual)
        self.eval_tasks = eval_tasks(settings)
        self.eval_task = self.eval_tasks[0]
        self.agent = Agent(self.env.obs_size, 3, settings.agent_config(), seed=settings.seed)
        self.buffer = ReplayBuffer(settings.buffer_size,
                                   self.env.obs_size, 3, seed=settings.seed + 2)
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
        (`omni_ddpg_agent.sweep`) without this module knowing of it."""
        self._begin_session()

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
        """Write ``checkpoint.pt`` (`omni_ddpg_agent.checkpoint`), the logs flushed first so
        that they are at least as far as the checkpoint."""
        if self._log is not None and not self._log.closed:
            self._log.flush()
        ckpt.save(self)
        self.saved_at = (self.global_step, self.agent.updates)

    @classmethod
    def resume(cls, out: Path, steps: int | None = None) -> Trainer:
        """The run in ``out`` as its checkpoint left it (``steps``: a new step budget)."""
        t = ckpt.resume(cls, out, steps)
        t._begin_session()
        return t

    # --- evaluation ---------------------------------------------------------------------

    def evaluate(self) -> dict[str, Any]:
        """One deterministic rollout per evaluation task (`eval_tasks`), logged to
        ``eval.jsonl``; ``rmse_m`` (what the stop criterion and the best actor go by) is
        the RMSE after ``settle`` s, for a resampling task the median over the validation
        references (each metric is the median; ``rmse_per_reference_m`` lists them)."""
        controller = self.residual.controller(self.agent.act, self.env.action_scale)
        plant = Plant(sim_config=sim_config(self.s))
        runs = [rollout(controller, task, plant, settle=self.s.settle)['metrics']
                for task in self.eval_tasks]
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

    # --- the pieces of the loop (also driven by online.py's OnlineLearner, the benches) ----

    def open_logs(self) -> None:
        """Open the scalar logs and the progress bar (`RunLog`); `close_logs` closes them."""
        self._log = RunLog(self.out, self.s.progress, self.s.steps, self.global_step)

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
        if self.global_step < self.s.learning_starts:
            return self.rng.uniform(-1.0, 1.0, size=(len(obs), 3))
        return np.clip(self.agent.act(obs) + self.noise(), -1.0, 1.0)

    def record(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
               next_obs: np.ndarray, terminated: np.ndarray, done: np.ndarray,
               episode_returns: np.ndarray | list[float] = ()) -> None:
        """Store transitions (``next_obs`` is the true next observation, also at episode
        ends; only termination stops bootstrapping) and count the steps."""
        self.buffer.add(obs, action, reward, next_obs, terminated.astype(np.float32))
        if done.any():
            self.noise.reset(done)
        for r in episode_returns:
            self.recent_returns.append(float(r))
            self.episodes += 1
            self.log('charts/episodic_return', float(r))
        self.global_step += len(obs)
        if self._log is not None:
            self._log.advance(len(obs))

    def learn(self) -> None:
        """The gradient updates owed for the steps so far; stops on a non-finite loss."""
        if self.global_step < self.s.learning_starts:
            return
        self.update_debt += self.s.updates_per_step * self.s.envs
        if self.s.lr_schedule == 'linear':  # from the step count alone: a resume continues it
            left = max(0.0, 1.0 - self.global_step / self.s.steps)
            self.agent.actor_optimizer.lr = self.agent.config.actor_lr * left
            self.agent.critic_optimizer.lr = self.agent.config.critic_lr * left
        while self.update_debt >= 1.0:
            self.update_debt -= 1.0
            last = self.update_debt < 1.0  # the losses of the last update are checked
            losses = self.agent.update(self.buffer.sample(self.s.batch_size), stats=last)
            if last:
                self.last_losses = losses
        losses = self.last_losses
        if losses and not all(math.isfinite(v) for k, v in losses.items()
                              if k != 'actor_loss' or self.agent.updates > 1):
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
                self._log.status(f'return {ret:.1f}  eval rmse {100 * row["rmse_m"]:.2f} cm  '
                                 f'{sps:.0f} steps/s')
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
        action = self.explore(self.obs)
        next_obs, reward, term, trunc, info = self.env.step(action)
        real_next = next_obs.copy()
        if 'final_obs' in info:
            real_next[info['done_idx']] = info['final_obs']
        self.record(self.obs, action, reward, real_next, term, term | trunc,
                    info.get('episode_return', ()))
        self.obs = next_obs
        self.learn()

    def run(self) -> dict[str, Any]:
        self.open_logs()
        try:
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
                'replay_bytes_per_transition': self.buffer.bytes_per_transition}


@contextlib.contextmanager
def report_on_sigusr1(trainer: Trainer) -> Iterator[None]:
    """``kill -USR1 PID`` prints ``{"omni_train_status": trainer.status()}`` on stderr
    (as ``dd`` reports on a signal), the run going on; nothing where signals cannot be
    taken (not the main thread, no SIGUSR1)."""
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


def main(argv: list[str] | None = None) -> int:
    ap = build_parser('omni-train', __doc__.split('\n')[0])
    args = ap.parse_args(argv)
    try:
        if args.resume:
            out = Path(args.resume)
            trainer = Trainer.resume(out, steps=args.steps)
            print(f'resuming {out} at step {trainer.global_step}', file=sys.stderr)
        else:
            s = settings_from_args(args)
            out = Path(s.out or f'runs/{s.task}-{s.algo}-{s.preset}-s{s.seed}')
            s.out = str(out)
            if (out / ckpt.FILE).exists():
                raise ValueError(f'{out} already holds a run; use --resume {out} or another '
                                 '--out')
            trainer = Trainer(s, out)
            (out / 'settings.json').write_text(json.dumps(s.to_dict(), indent=2))
        with report_on_sigusr1(trainer):
            summary = trainer.run()
    except (ValueError, PolicyFileError) as err:
        print(f'omni-train: error: {err}', file=sys.stderr)
        return 2
    except TrainingDiverged as err:
        print(f'omni-train: training diverged: {err}', file=sys.stderr)
        return 3
    except OSError as err:
        print(f'omni-train: cannot write the run: {err}', file=sys.stderr)
        return 4
    best = summary['best_eval']
    print(json.dumps({k: summary[k] for k in ('task', 'algo', 'preset', 'seed', 'steps',
                                              'wall_time_s', 'stop_reason')}))
    if best:
        print(f"best evaluation: RMSE {100 * best['rmse_m']:.2f} cm, final error "
              f"{100 * best['final_error_m']:.2f} cm at step {best['step']}; "
              f'actor in {out / "actor.pt"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
