"""Training settings: one dataclass, every field documented, and the presets.

`TrainSettings` is what ``omni-train`` exposes as flags (``--actor-lr 1e-4`` and so on);
a preset fills the fields first and explicit flags override it. It is the learner's
`AgentConfig` (omni_ddpg_agent.learning.config: network sizes, learning rates, tau, TD3...)
with the training run's settings added: each setting is defined once, in one of the two
classes, and ``--help`` shows the two groups. A run folder's ``settings.json`` and a checkpoint's
settings are the flat dictionary of all fields (`to_dict`, `from_dict`).

Presets:

* ``paper``: the paper's DDPG settings (MATLAB R2019a Reinforcement Learning Toolbox):
  gamma 0.99, minibatch 128, buffer 1e6, tau 1e-3 with a soft target update per gradient step,
  Ornstein-Uhlenbeck noise with theta 1, Ts 1 and sigma 0.1 (so uncorrelated N(0, 0.1^2)
  in action units, the action range being [-1, 1]), Adam 1e-3 for actor and critic,
  gradient threshold 1 with MATLAB's per-tensor "l2norm", L2 regularisation 1e-5. The
  paper gives no network sizes; MATLAB's examples use 400-300, which this preset takes.
* ``default``: what learns fastest here (see the package README for the measurements):
  a smaller 128-128 network (more updates per second on 2 cores), tau 5e-3 (targets
  follow 5x sooner), batch 128, Gaussian noise of 0.1, no gradient clipping or weight
  decay (neither helped), 8 parallel robots with start-pose noise so that the buffer
  holds varied errors from the first episodes.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import math
import shlex
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import yaml

from omni_sim.params import DRIVE_MODES
from omni_sim.realistic.effects import read_plant_file
from omni_sim.references import kinds
from omni_sim.rewards import REWARDS, TrackingReward
from omni_sim.tracking import OBSERVATIONS, PRIVILEGED_SIZE, TaskConfig

from ..actors.record import read_record
from ..control.controllers import read_controller_file
from ..control.policy_controller import SATURATIONS
from ..control.residual import RESIDUALS
from ..learning.config import ALGOS, GRAD_CLIP_METHODS, AgentConfig

#: how the learning rates change over a run (`TrainSettings.lr_schedule`).
LR_SCHEDULES = ('constant', 'linear')
#: the exploration noises (`TrainSettings.noise`).
NOISES = ('gaussian', 'ou')
#: what can stop a run early (`TrainSettings.stop_metric`).
STOP_METRICS = ('rmse', 'reward', 'none')
PRESETS: dict[str, dict[str, Any]] = {
    'paper': {
        'hidden': (400, 300), 'gamma': 0.99, 'batch_size': 128, 'buffer_size': 1_000_000,
        'tau': 1e-3, 'noise': 'ou', 'noise_sigma': 0.1, 'noise_theta': 1.0, 'noise_ts': 1.0,
        'actor_lr': 1e-3, 'critic_lr': 1e-3, 'grad_clip': 1.0, 'grad_clip_method': 'l2norm',
        'weight_decay': 1e-5, 'envs': 1, 'init_pose_noise': 0.0,
    },
    'default': {},
}


@dataclass
class TrainSettings(AgentConfig):
    """Everything a training run depends on: the learner's settings (`AgentConfig`'s
    fields, first) and the run's."""

    task: str = 'circle'
    """the reference's kind: 'circle' or 'point' (the paper's), or any of
    omni_sim.references.kinds() ('figure8', 'square', 'lane_change', ...)."""
    trajectory: str = ''
    """the kind's parameters as a JSON or YAML mapping, e.g. '{"a": 1.2, "period": 25}'
    ('': the kind's defaults)."""
    preset: str = 'default'
    """'paper': the paper's MATLAB settings (400-300 networks, one robot, tau 1e-3, OU noise,
    gradient threshold 1, L2 1e-5), or 'default': what learns fastest here (128-128, 8
    robots, tau 5e-3, Gaussian noise); flags given override it."""
    seed: int = 0
    """seeds networks, exploration, replay sampling and start poses."""
    drive: str = 'velocity'
    """the simulator's drive the actor commands: 'velocity' (the action is wheel-speed
    setpoints, a fraction of 40 rad/s, through the drive's feedforward and PI loop) or
    'voltage' (the action is the model's input u itself, a fraction of u_max: the learner
    faces the dynamics, as in the paper). The actor file records it (``drive_mode``)."""
    steps: int = 400_000
    """environment steps in all (over all parallel robots)."""
    envs: int = 8
    """robots simulated in parallel."""
    out: str = ''
    """run folder ('': runs/<task>-<algo>-<preset>-s<seed>)."""
    lr_schedule: str = 'constant'
    """'constant', or 'linear': both learning rates fall in proportion to the steps left,
    from actor_lr and critic_lr at step 0 to 0 at `steps` (the policy moves less and less
    between the late evaluations)."""
    batch_size: int = 128
    """minibatch size."""
    buffer_size: int = 1_000_000
    """replay buffer capacity, transitions."""
    learning_starts: int = 5_000
    """environment steps before learning: of uniform random actions, or with init_actor of
    that actor and the exploration noise."""
    init_actor: str = ''
    """start from this actor file's weights (fine-tuning, e.g. on the plant omni-sysid
    identified from a robot's bag, plant_file); its network, observation, drive, control
    period and residual must be this run's, and it is one actor (fine-tune an ensemble's
    seeds one by one and fold them again). On omni-train's command line the other settings
    default to those the actor was trained with (its record's), the flags given replacing
    them. The starting actor is evaluated at step 0, so the run's best actor is never worse
    on its evaluation plants than where it started; see actor_warmup. Empty: a new actor."""
    updates_per_step: float = 0.25
    """gradient updates per environment step."""
    noise: str = 'gaussian'
    """exploration noise: 'gaussian' or 'ou' (MATLAB's update)."""
    noise_sigma: float = 0.1
    """noise standard deviation, normalised action units."""
    noise_theta: float = 1.0
    """OU mean attraction constant."""
    noise_ts: float = 1.0
    """OU sample time (MATLAB's Ts)."""
    observation: str = 'error'
    """'error' (robot-frame tracking errors) or 'paper' (the paper's observation). 'error'
    holds what a dynamic controller needs, so it serves the 'voltage' drive too: the
    robot-frame pose errors, the reference's velocity and acceleration in the robot frame,
    the body velocities vx, vy, omega and the previous action (u / u_max with 'voltage')."""
    reward: str = 'tracking'
    """'tracking', 'r1' or 'r2'."""
    reward_weights: str = ''
    """the 'tracking' reward's weights that differ from omni_sim.rewards.TrackingReward's,
    as a JSON or YAML mapping, e.g. '{"w_heading": 0.5}' (w_pos per m, w_log, e0 in m,
    w_heading per rad, w_heading_log, phi0 in rad, w_rate; '': its defaults)."""
    residual: str = 'none'
    """residual learning: the action is added to a classical controller's command, 'pid'
    (controllers.WorldPID), 'pd' (the same without its integral) or 'feedforward' (the
    reference velocity through the inverse kinematics); 'none': the action is the command
    (omni_ddpg_agent.control.residual)."""
    residual_scale: float = 0.25
    """residual: a full action adds this fraction of the wheel-speed bound (0.25: 10 rad/s)."""
    residual_saturation: str = 'clip'
    """residual: a total command past the wheel-speed bound is clipped per wheel ('clip',
    which turns the body twist) or divided, all three wheels by one factor ('scale', which
    keeps the twist's direction)."""
    residual_integral_zone: float = 0.0
    """residual 'pid': the base's integrals grow only while the position error is at
    most this (m; conditional integration, so a start offset does not wind them up; 0:
    always)."""
    residual_ki: float = 1.0
    """residual 'pid': the base's integral gain on the world-frame error (1/s^2; 1: the
    'pid' controller's)."""
    residual_ki_body: float = 0.0
    """residual 'pid': the base's integral gain on the error in the robot frame (1/s^2;
    it cancels a steady offset that turns with the robot, see
    controllers.WorldPID.ki_body)."""
    residual_base_file: str = ''
    """residual 'pid': the base's gains from this controller file of a 'pid' (as
    studies/tune_baselines.py writes them, policies/baselines/pid.json); they replace the
    residual_ki, residual_ki_body and residual_integral_zone settings. Empty: those."""
    residual_observe_integral: bool = False
    """residual 'pid' with residual_ki 0: the actor observes what the base's robot-frame
    integral adds to the velocity (two more observation values, see
    omni_ddpg_agent.control.residual), so that it can be trained with that integral in the loop."""
    residual_history: int = 0
    """with a residual base and the 'error' observation: the actor also observes the last
    this many periods' estimated body velocity and command (6 values each, frame stacking:
    how this plant draw answers its commands; omni_ddpg_agent.control.residual); 0: none."""
    episode_length: float = 0.0
    """s per episode (0: the task's default)."""
    init_pose_noise: float = 0.05
    """std of the training start pose around the origin (m, rad); evaluation starts at 0."""
    resample: bool = True
    """with task 'random': every episode of every robot a new reference from the training
    distribution, started up to 0.5 m and 0.5 rad off it (init_pose_noise does not apply;
    trajectory holds omni_sim.distribution.ReferenceDistribution's ranges; evaluations on
    the validation references, omni_ddpg_agent.training.trainer.eval_tasks); --no-resample:
    the one 'random' reference that trajectory gives."""
    domain_randomization: bool = False
    """per robot and episode: mass, inertias and friction scaled in [0.8, 1.2], odometry
    noise (0.002) on the observation, one control period of command latency with
    probability 0.5 (omni_sim.distribution.DomainRandomization); evaluations stay nominal."""
    plant_file: str = ''
    """train (and evaluate) on the realistic plant of this plant YAML (omni-sysid writes
    one; omni_sim.realistic): the policy observes its estimator's state, rewards are on its
    ground truth; empty: the paper's plant."""
    plant_family: str = ''
    """train on draws of the realistic plant (omni_sim.realistic.effects.draw_plant) around
    this parameter base ('paper', 'plausible', or 'both': the robots alternate), robot i of
    run seed s on the training draw of seed 1000 (s + 1) + i (below 800000: never an
    evaluation's); the policy observes its estimator's state, rewards are on the ground
    truth; its evaluations run on the validation draws 800000 (and 800001 for 'plausible'
    with 'both'). Empty: the paper's plant (or plant_file's)."""
    eval_every: int = 10_000
    """environment steps between deterministic evaluations."""
    settle: float = 5.0
    """s left out of the evaluation RMSE."""
    stop_metric: str = 'rmse'
    """what stops training early: 'rmse' (m, evaluation), 'reward' (evaluation return), or
    'none'."""
    stop_threshold: float = 0.0
    """stop when the windowed average of stop_metric passes this (rmse below it, reward
    above it); 0: never."""
    stop_window: int = 3
    """evaluations in the window."""
    checkpoint_every: int = 20_000
    """environment steps between checkpoints."""
    max_minutes: float = 0.0
    """stop after this wall time (0: no limit)."""
    threads: int = 1
    """torch threads (1 is fastest for these network sizes on 2 cores)."""
    flush_denormals: bool = True
    """treat subnormal floats as zero (torch.set_flush_denormal, for the whole process):
    weight decay and Adam's second moments otherwise leave subnormal values in the
    networks that slow every matrix product, by 10x and more with the paper preset."""
    progress: bool = True
    """show a progress bar."""

    def agent_config(self) -> AgentConfig:
        """The learner's settings alone (these settings' `AgentConfig` fields)."""
        return AgentConfig(**{f.name: getattr(self, f.name) for f in fields(AgentConfig)})

    def validate(self) -> None:
        """Raise ValueError on a setting of the wrong type or out of range, naming it (also
        on construction; see `omni_ddpg_agent.learning.ddpg.check_field_types`)."""
        super().validate()
        checks = [
            (self.preset in PRESETS, f'preset must be one of {sorted(PRESETS)}'),
            (self.steps > 0, 'steps must be positive'),
            (self.envs > 0, 'envs must be positive'),
            (self.batch_size > 0, 'batch_size must be positive'),
            (self.buffer_size >= self.batch_size, 'buffer_size must be >= batch_size'),
            (self.updates_per_step >= 0, 'updates_per_step must be >= 0'),
            (self.noise in NOISES, 'noise must be gaussian or ou'),
            (self.noise_sigma >= 0, 'noise_sigma must be >= 0'),
            (self.eval_every > 0, 'eval_every must be positive'),
            (self.checkpoint_every > 0, 'checkpoint_every must be positive'),
            (self.stop_metric in STOP_METRICS, 'stop_metric must be rmse, reward or none'),
            (self.stop_window > 0, 'stop_window must be positive'),
            (self.threads > 0, 'threads must be positive'),
            (self.lr_schedule in LR_SCHEDULES, f'lr_schedule must be one of {LR_SCHEDULES}'),
            (self.residual in RESIDUALS, f'residual must be one of {RESIDUALS}'),
            (self.residual_scale > 0, 'residual_scale must be positive'),
            (self.residual_saturation in SATURATIONS,
             f'residual_saturation must be one of {SATURATIONS}'),
            (self.residual_integral_zone >= 0, 'residual_integral_zone must be >= 0 m'),
            (self.residual_integral_zone == 0 or self.residual == 'pid',
             "residual_integral_zone is the 'pid' base's (residual pid)"),
            (self.residual_ki == 1.0 or self.residual == 'pid',
             "residual_ki is the 'pid' base's (residual pid)"),
            (self.residual_ki_body == 0.0 or self.residual == 'pid',
             "residual_ki_body is the 'pid' base's (residual pid)"),
            (math.isfinite(self.residual_ki) and math.isfinite(self.residual_ki_body),
             'residual_ki and residual_ki_body must be finite'),
            (self.residual_ki >= 0 and self.residual_ki_body >= 0,
             'residual_ki and residual_ki_body must be >= 0, 1/s^2'),
            (not self.residual_observe_integral
             or (self.residual == 'pid' and self.residual_ki == 0),
             "residual_observe_integral observes the robot-frame integral of a 'pid' base "
             'with residual_ki 0'),
            (self.critic_extra in (0, PRIVILEGED_SIZE),
             f"critic_extra must be 0 or {PRIVILEGED_SIZE} (the estimator's error, "
             'omni_sim.tracking.TrackingVecEnv.privileged)'),
            (not self.critic_extra or bool(self.plant_family or self.plant_file),
             'critic_extra (a privileged critic) needs a realistic plant (plant_family or '
             'plant_file): elsewhere nothing is hidden from the actor'),
            (not self.residual_history
             or (self.residual != 'none' and self.observation == 'error'),
             "residual_history needs a residual base and the 'error' observation"),
            (self.residual_saturation == 'clip' or self.residual != 'none',
             'residual_saturation needs a residual base (residual pid, pd or feedforward)'),
            (self.drive in DRIVE_MODES, f'drive must be one of {DRIVE_MODES}, got {self.drive!r}'),
            (self.residual == 'none' or self.drive == 'velocity',
             "residual needs drive 'velocity' (its base controllers command wheel speeds)"),
            (not (self.plant_file and self.domain_randomization),
             "domain_randomization perturbs the paper's plant; a plant_file is a plant of "
             'its own'),
            (self.plant_family in ('', 'paper', 'plausible', 'both'),
             f"plant_family must be 'paper', 'plausible', 'both' or empty, got "
             f'{self.plant_family!r}'),
            (not (self.plant_family and (self.plant_file or self.domain_randomization)),
             'plant_family draws the plants: no plant_file, no domain_randomization'),
            (not self.residual_base_file or self.residual == 'pid',
             "residual_base_file gives a 'pid' base its gains (residual pid)"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        if self.plant_file:
            read_plant_file(self.plant_file)  # a bad file is refused before training
        if self.residual_base_file:
            base_gains(self.residual_base_file)  # so is a bad controller file
        if self.reward_weights.strip() and self.reward != 'tracking':
            raise ValueError("reward_weights are the 'tracking' reward's; reward is "
                             f'{self.reward!r}')
        self.tracking_reward()
        # the task's own validation
        TaskConfig(task=self.task, trajectory=self.trajectory_params(), resample=self.resamples())

    def resamples(self) -> bool:
        """Whether training draws a new reference every episode (task 'random' with
        ``resample``)."""
        return self.task == 'random' and self.resample

    def trajectory_params(self) -> dict[str, Any]:
        """``trajectory`` parsed: the kind's parameters by name."""
        return parse_mapping('trajectory', self.trajectory)

    def tracking_reward(self) -> TrackingReward:
        """The 'tracking' reward's weights: ``reward_weights`` over the defaults."""
        given = parse_mapping('reward_weights', self.reward_weights)
        known = {f.name for f in fields(TrackingReward)}
        unknown = sorted(map(str, set(given) - known))
        if unknown:
            raise ValueError(f'reward_weights: unknown {unknown}; known: {sorted(known)}')
        for key, value in given.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value < 0.0:
                raise ValueError(f'reward_weights: {key} must be a number >= 0, got {value!r}')
            if key in ('e0', 'phi0') and value == 0.0:
                raise ValueError(f'reward_weights: {key} must be positive')
        return TrackingReward(**{k: float(v) for k, v in given.items()})

    def to_dict(self) -> dict[str, Any]:
        """All fields; ``trajectory`` only when given, the residual's and the CAPS terms'
        settings only when they are on (the residual's saturation, integral zone and
        integral gains and its observation, the learning-rate schedule and the action
        penalty, and n_step, only when not their defaults),
        ``resample`` only with task 'random', ``domain_randomization`` only when on,
        ``plant_file`` only when given and ``drive`` only when 'voltage',
        so that the settings of a run without them read as they did before those fields
        existed."""
        d = dataclasses.asdict(self)
        if not d['trajectory']:
            del d['trajectory']
        if not d['reward_weights']:
            del d['reward_weights']
        if self.residual == 'none':
            del d['residual'], d['residual_scale']
        for key, default in (('residual_saturation', 'clip'), ('residual_integral_zone', 0.0),
                             ('residual_ki', 1.0), ('residual_ki_body', 0.0),
                             ('lr_schedule', 'constant'), ('action_penalty', 0.0),
                             ('residual_observe_integral', False), ('residual_history', 0),
                             ('init_actor', ''), ('actor_warmup', 0),
                             ('actor_zero_init', False), ('critic_extra', 0), ('n_step', 1)):
            if d[key] == default:
                del d[key]
        if self.caps_temporal == 0.0 and self.caps_spatial == 0.0:
            del d['caps_temporal'], d['caps_spatial'], d['caps_sigma']
        if self.task != 'random':
            del d['resample']
        if not self.domain_randomization:
            del d['domain_randomization']
        if self.drive == 'velocity':
            del d['drive']
        for key in ('plant_file', 'plant_family', 'residual_base_file'):
            if not d[key]:
                del d[key]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainSettings:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f'unknown settings {sorted(unknown, key=repr)}')
        return cls(**d)


def _field_docs(cls: type) -> dict[str, str]:
    """The one-line docstrings under each field of the dataclass ``cls`` and of the
    dataclasses it derives from (read from their source)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = ast.parse(inspect.getsource(klass)).body[0].body
        for node, nxt in zip(body, body[1:]):
            if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) \
                    and isinstance(nxt.value, ast.Constant):
                docs[node.target.id] = ' '.join(str(nxt.value.value).split())
    return docs


AGENT_FIELDS = frozenset(f.name for f in fields(AgentConfig))
"""The settings of the learner (the rest are the training run's)."""
#: The settings that name one of a few values: their flags take only those (``--help`` lists
#: them), each from where the values are defined.
CHOICES: dict[str, Callable[[], tuple[str, ...]]] = {
    'algo': lambda: ALGOS, 'grad_clip_method': lambda: GRAD_CLIP_METHODS,
    'task': kinds, 'preset': lambda: tuple(PRESETS), 'drive': lambda: DRIVE_MODES,
    'lr_schedule': lambda: LR_SCHEDULES, 'noise': lambda: NOISES,
    'observation': lambda: OBSERVATIONS, 'reward': lambda: REWARDS,
    'residual': lambda: RESIDUALS, 'residual_saturation': lambda: SATURATIONS,
    'stop_metric': lambda: STOP_METRICS,
}


def _shown(value: Any) -> str:
    """A default as a user types it: ``128 128``, ``circle``, ``''`` for an empty text."""
    if isinstance(value, tuple):
        return ' '.join(map(str, value))
    if value == '':
        return "''"
    return str(value)


def build_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """A flag per `TrainSettings` field (``--actor-lr`` for ``actor_lr``), each with its
    docstring and default as help, in two groups; a flag not given is None (the preset's
    value or the field's default applies, see `settings_from_args`)."""
    ap = argparse.ArgumentParser(prog=prog, description=description)
    run = ap.add_argument_group('the training run')
    learner = ap.add_argument_group('the learner (DDPG/TD3)')
    docs = _field_docs(TrainSettings)
    defaults = TrainSettings()
    for f in fields(TrainSettings):
        flag = '--' + f.name.replace('_', '-')
        default = getattr(defaults, f.name)
        text = f'{docs[f.name]} (default: {_shown(default)})'.replace('%', '%%')
        kw: dict[str, Any] = {'dest': f.name, 'default': None, 'help': text}
        if f.name in CHOICES:
            kw['choices'] = CHOICES[f.name]()
        if f.name == 'out':
            kw['metavar'] = 'DIR'
        group = learner if f.name in AGENT_FIELDS else run
        if isinstance(default, bool):
            group.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
        elif isinstance(default, tuple):
            group.add_argument(flag, type=int, nargs='+', **kw)
        else:
            group.add_argument(flag, type=type(default), **kw)
    run.add_argument('--seeds', metavar='SEED', type=int, nargs='+', default=None,
                     help='train these seeds of the recipe in one process, as one batched '
                          'learner (each seed as it would be alone; run folders OUT-sSEED)')
    run.add_argument('--resume', metavar='DIR', nargs='+', default=None,
                     help='continue the run in DIR from its checkpoint (several: the seeds '
                          'of a --seeds run, as one batched learner again)')
    return ap


def recorded_settings(path: str) -> dict[str, Any]:
    """The training settings an actor file records (``settings``), less its run folder."""
    record = read_record(path)
    if 'settings' not in record:
        raise ValueError(f'{path}: the actor records no training settings; give them as '
                         'flags')
    d = json.loads(record['settings']) if isinstance(record['settings'], str) \
        else dict(record['settings'])
    d.pop('out', None)
    return d


def settings_from_args(args: argparse.Namespace) -> TrainSettings:
    """Preset values first, then the flags given on the command line; with
    ``--init-actor`` the settings that actor was trained with come first instead (a
    plant given by flag, ``plant_file`` or ``plant_family``, replaces the recorded one)."""
    given = {f.name: getattr(args, f.name) for f in fields(TrainSettings)
             if getattr(args, f.name, None) is not None}
    if given.get('init_actor'):
        base = recorded_settings(given['init_actor'])
        if {'plant_file', 'plant_family'} & set(given):
            base.pop('plant_file', None), base.pop('plant_family', None)
        if 'hidden' in base:
            base['hidden'] = tuple(base['hidden'])
        return TrainSettings(**{**base, **given})
    preset = given.get('preset', 'default')
    if preset not in PRESETS:
        raise ValueError(f'preset must be one of {sorted(PRESETS)}, got {preset!r}')
    return TrainSettings(**{**PRESETS[preset], **given})


def settings_from_flags(flags: str, prog: str = 'omni-train') -> TrainSettings:
    """The settings of ``omni-train`` flags given as one string (agent_node's
    ``train_args``, the ``train`` set-up's), split as a shell splits them; ValueError
    naming what is wrong (argparse's own message included), never SystemExit."""
    try:
        words = shlex.split(flags)
    except ValueError as err:
        raise ValueError(f'{prog}: cannot split {flags!r}: {err}') from None
    parser = build_parser(prog, '')
    parser.exit_on_error = False
    try:
        args, unknown = parser.parse_known_args(words)
    except argparse.ArgumentError as err:
        raise ValueError(f'bad omni-train flags {flags!r}: {err}') from None
    if unknown:
        raise ValueError(f'bad omni-train flags {flags!r}: unrecognized arguments: '
                         f'{" ".join(unknown)} (omni-train --help lists them)')
    if args.resume is not None:
        raise ValueError(f'{prog}: --resume is not one of these flags (a resume is its own '
                         'setting)')
    if args.seeds is not None:
        raise ValueError(f'{prog}: --seeds is not one of these flags (one seed: --seed)')
    return settings_from_args(args)


def parse_mapping(name: str, text: str) -> dict[str, Any]:
    """``text`` (setting ``name``) parsed as a JSON or YAML mapping ('' : empty)."""
    if not text.strip():
        return {}
    try:  # JSON is YAML too
        params = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f'{name} is not a JSON or YAML mapping: {err}') from None
    if not isinstance(params, dict):
        raise ValueError(f'{name} must be a mapping of parameters, got {text!r}')
    return params


def base_gains(path: str) -> dict[str, Any]:
    """The gains of the 'pid' controller file ``path`` (ValueError naming it otherwise)."""
    name, gains = read_controller_file(path)
    if name != 'pid':
        raise ValueError(f"{path}: residual_base_file needs a 'pid' controller file, not "
                         f'{name!r}')
    return gains
