"""Evaluating a controller on realistic plants (ROS-free; ``omni-eval --plant``).

A `PlantSpec` names the plants: held-out draws of the realistic plant around a parameter
base (`omni_sim.realistic.effects.draw_plant`, seeds from
`omni_sim.realistic.effects.PLANT_EVAL_SEED_MIN` up: no recipe is tuned on them), a plant
file (the YAML ``omni-sysid`` writes), and the engine: the analytic plant or MuJoCo. On
each plant the controller runs one deterministic episode, fed by the estimator
(`omni_sim.realistic.robot`), scored on the ground truth (`rollout`). `summary` gives the
median and the 90th percentile of a metric over the plants with percentile-bootstrap 95 %
confidence intervals.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from omni_sim.realistic.effects import (
    PLANT_BASES,
    PLANT_EVAL_SEED_MIN,
    PlantDraw,
    draw_plant,
    read_plant_file,
    typical_plant,
)
from omni_sim.realistic.estimator import EkfConfig
from omni_sim.realistic.plant import realistic_config
from omni_sim.realistic.robot import ENGINES, PLANTS
from omni_sim.tracking import TaskConfig

from .rollout import Plant, rollout, rollout_plants

PLANT_KINDS = PLANTS
#: bootstrap resamples of `summary` (its generator is seeded: the same figures everywhere).
BOOTSTRAP = 2000


@dataclass(frozen=True)
class PlantSpec:
    """The plants an evaluation runs on.

    :param kind: ``'realistic'`` (the analytic plant) or ``'mujoco'``.
    :param base: the parameter base the draws are around (`PLANT_BASES`).
    :param draws: how many held-out draws (seeds ``seed_start`` on); 0: the base's
        typical plant (every effect at the middle of its range).
    :param seed_start: the first draw's seed (at least `PLANT_EVAL_SEED_MIN` for a fair
        evaluation; lower seeds are refused unless ``allow_training_seeds``).
    :param file: a plant file instead of the draws.
    """

    kind: str = 'realistic'
    base: str = 'paper'
    draws: int = 20
    seed_start: int = PLANT_EVAL_SEED_MIN
    file: str | None = None
    allow_training_seeds: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        if self.kind not in PLANT_KINDS[1:]:
            raise ValueError(f'plant must be one of {PLANT_KINDS}, got {self.kind!r}')
        if self.base not in PLANT_BASES:
            raise ValueError(f'plant base must be one of {sorted(PLANT_BASES)}, got '
                             f'{self.base!r}')
        if isinstance(self.draws, bool) or not isinstance(self.draws, int) or self.draws < 0:
            raise ValueError(f'plant draws must be a whole number >= 0, got {self.draws!r}')
        if self.seed_start < PLANT_EVAL_SEED_MIN and not self.allow_training_seeds:
            raise ValueError(f'plant seeds below {PLANT_EVAL_SEED_MIN} are for training; an '
                             f'evaluation draws from {PLANT_EVAL_SEED_MIN} up, got '
                             f'{self.seed_start}')

    @property
    def engine(self) -> str:
        return 'mujoco' if self.kind == 'mujoco' else ENGINES[0]

    def plants(self) -> list[PlantDraw]:
        if self.file is not None:
            return [read_plant_file(self.file)]
        if self.draws == 0:
            return [typical_plant(self.base)]
        return [draw_plant(self.seed_start + i, self.base) for i in range(self.draws)]

    def describe(self) -> str:
        engine = 'MuJoCo' if self.kind == 'mujoco' else 'the analytic realistic plant'
        if self.file is not None:
            return f'{engine}, the plant of {self.file}'
        if self.draws == 0:
            return f"{engine}, the {self.base} base's typical plant"
        return (f'{engine}, {self.draws} held-out draws around the {self.base} base (seeds '
                f'{self.seed_start}-{self.seed_start + self.draws - 1})')

    def as_dict(self) -> dict[str, Any]:
        return {'kind': self.kind, 'base': self.base, 'draws': self.draws,
                'seed_start': self.seed_start, 'file': self.file}


def summary(values: Sequence[float], seed: int = 0) -> dict[str, float]:
    """Median and 90th percentile of ``values`` with percentile-bootstrap 95 % confidence
    intervals (`BOOTSTRAP` resamples), the mean, and the count."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {'n': 0}
    rng = np.random.default_rng(seed)
    resampled = v[rng.integers(0, v.size, size=(BOOTSTRAP, v.size))]
    med = np.median(resampled, axis=1)
    p90 = np.percentile(resampled, 90, axis=1)
    return {'n': int(v.size), 'mean': float(v.mean()), 'median': float(np.median(v)),
            'median_ci': [float(np.percentile(med, 2.5)), float(np.percentile(med, 97.5))],
            'p90': float(np.percentile(v, 90)),
            'p90_ci': [float(np.percentile(p90, 2.5)), float(np.percentile(p90, 97.5))]}


def _controllers(factory, n: int) -> list | None:
    """``n`` controllers that share no state (copies of the factory's), or None where the
    controller cannot be copied (an ONNX session)."""
    first = factory()
    try:
        return [first] + [copy.deepcopy(first) for _ in range(n - 1)]
    except (TypeError, copy.Error, RuntimeError):
        return None


def evaluate_plants(controller_factory, task: TaskConfig, drive_mode: str, spec: PlantSpec,
                    settle: float = 5.0, seed: int = 0,
                    ekf: EkfConfig | None = None) -> dict[str, Any]:
    """One episode on each of ``spec``'s plants; per plant its metrics, and the summary of
    the position RMSE (and of the heading RMSE and the estimator's error).

    The plants run as one batch (`rollout_plants`, copies of the controller, the sensors'
    noise from one stream seeded with ``seed``); a controller that cannot be copied runs
    on one plant after the other (the k-th plant's noise seeded with ``seed + k``).

    :param controller_factory: a function giving a controller (its state is reset for
        every episode anyway).
    :param ekf: the estimator's noises (None: `EkfConfig`'s defaults).
    """
    config = realistic_config(drive_mode=drive_mode)
    plants = spec.plants()
    controllers = _controllers(controller_factory, len(plants))
    if controllers is not None and hasattr(controllers[0], 'for_plant'):
        # a controller whose model depends on the plant (MPC on the identified model, the
        # oracle): each plant's own
        controllers = [c.for_plant(plant) for c, plant in zip(controllers, plants, strict=True)]
    if controllers is None or len(plants) == 1:  # one plant after the other
        controller = controller_factory() if controllers is None else controllers[0]
        outs = [rollout(controller, task, Plant(sim_config=config, realistic=plant,
                                                engine=spec.engine, seed=seed + k, ekf=ekf),
                        settle)
                for k, plant in enumerate(plants)]
    else:
        outs = rollout_plants(controllers, task, plants, config, spec.engine, seed, settle,
                              ekf)
    per_plant = []
    for plant, out in zip(plants, outs, strict=True):
        m = out['metrics']
        m['plant_seed'] = plant.seed
        per_plant.append(m)
    keys = ('rmse_m', 'max_error_m', 'heading_rmse_rad', 'estimate_rmse_m')
    return {'plants': spec.as_dict(), 'description': spec.describe(), 'per_plant': per_plant,
            **{f'{key}_summary': summary([m[key] for m in per_plant]) for key in keys}}


def format_ci(s: dict[str, float], key: str, scale: float = 100.0, digits: int = 2) -> str:
    """``value [low, high]`` of a summary entry (``'median'`` or ``'p90'``), scaled (cm)."""
    if not s.get('n'):
        return '-'
    lo, hi = s[f'{key}_ci']
    return f'{scale * s[key]:.{digits}f} [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]'
