"""K seeds of one recipe trained as one batched learner, in one process (``omni-train
--seeds 0 1 2``; ROS-free).

A `SeedGroup` holds one `Trainer` per seed, each with its own run folder, robots, replay
buffer, noise and random generator, exactly as it would have alone; only the gradient
updates are shared: the seeds' learners are stacked into one
`omni_ddpg_agent.learning.ddpg.BatchedAgent`, and each update step trains all of them on
a minibatch of each seed's own buffer. Every seed's run is then the run it would have
alone, bit for bit (the batched learner rounds as the lone one does: the tests train a
group and the seeds alone and compare their weights), and each seed's folder holds what
a lone run writes: its logs, evaluations, checkpoints (in the lone format: a seed's
checkpoint resumes alone, or with the others), actors and summary.

A seed that stops early (its stop criterion, or its time limit) leaves the batch; the
others go on. A group resumed from checkpoints that were written at different steps (a
kill between two seeds' writes) first brings the seeds that are behind up to the others,
alone (the same run, since alone and batched are the same).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..learning.ddpg import Agent, BatchedAgent, stack_batches
from .settings import TrainSettings
from .trainer import Trainer

#: the settings in which the seeds of a group may differ
PER_SEED = ('seed', 'out')


def seed_folder(out: str, seed: int) -> Path:
    """Seed ``seed``'s run folder of a group whose folder is ``out``: ``OUT-sSEED``."""
    return Path(f'{out}-s{seed}')


class SeedGroup:
    """The trainers of K seeds of one recipe, run with one batched learner.

    :param trainers: one per seed: the same settings but `PER_SEED`, each built (or
        resumed) as a lone trainer; their learners are taken over by the batch.
    """

    def __init__(self, trainers: list[Trainer]) -> None:
        if not trainers:
            raise ValueError('a seed group needs at least one trainer')
        recipe = _recipe(trainers[0].s)
        for t in trainers[1:]:
            other = _recipe(t.s)
            differ = sorted(k for k in recipe if recipe[k] != other[k])
            if differ:
                raise ValueError(f'the seeds of a group must share their settings but seed '
                                 f'and out; {t.out} differs in {", ".join(differ)}')
        seeds = [t.s.seed for t in trainers]
        if len(set(seeds)) != len(seeds):
            raise ValueError(f'the seeds of a group must differ: {seeds}')
        self.trainers = trainers
        self.active: list[Trainer] = []
        self.batch: BatchedAgent | None = None

    @classmethod
    def create(cls, settings: TrainSettings, seeds: list[int], out: str) -> SeedGroup:
        """New trainers of ``settings`` for ``seeds``, in `seed_folder` ``(out, seed)``."""
        trainers = []
        for seed in seeds:
            s = TrainSettings.from_dict({**settings.to_dict(), 'seed': seed,
                                         'out': str(seed_folder(out, seed))})
            trainers.append(Trainer(s, Path(s.out)))
        return cls(trainers)

    @classmethod
    def resume(cls, outs: list[Path], steps: int | None = None) -> SeedGroup:
        """The runs in ``outs`` as their checkpoints left them, as one group."""
        return cls([Trainer.resume(out, steps=steps) for out in outs])

    def status(self) -> dict[str, Any]:
        """Every seed's `Trainer.status` (what SIGUSR1 prints)."""
        return {'seeds': [t.status() for t in self.trainers]}

    # --- the batch ---------------------------------------------------------------------

    def _unbatch(self) -> None:
        """Give every trainer of the batch its lone learner back, as it stands."""
        if self.batch is None:
            return
        for t, agent in zip(self.active, self.batch.split(), strict=True):
            t.agent = agent
        self.batch = None

    def _rebatch(self, active: list[Trainer]) -> None:
        self._unbatch()
        self.active = active
        if active:
            lone = [t.agent for t in active]
            assert all(isinstance(a, Agent) for a in lone)
            self.batch = BatchedAgent(lone)
            for k, t in enumerate(active):
                t.agent = self.batch.seed_view(k)

    def learn(self) -> None:
        """The updates owed by every active seed (the same number: they step together),
        each one step of the batched learner; stops on a non-finite loss."""
        owed = {t.owed_updates() for t in self.active}
        if len(owed) != 1:
            raise RuntimeError(f'the seeds owe different numbers of updates: {owed}')
        n = owed.pop()
        assert self.batch is not None
        for u in range(n):
            batch = stack_batches([t.buffer.sample(t.s.batch_size) for t in self.active])
            if u == n - 1:
                for t, losses in zip(self.active, self.batch.updates_per_seed(batch),
                                     strict=True):
                    t.last_losses = losses
            else:
                self.batch.update(batch, stats=False)
        for t in self.active:
            t.check_losses()

    # --- the loop ----------------------------------------------------------------------

    def _catch_up(self) -> None:
        """Seeds whose checkpoints are behind the others' step alone to the latest step."""
        target = max(t.global_step for t in self.trainers)
        for t in self.trainers:
            while t.global_step < min(target, t.s.steps):
                t.step()
                t.periodic()

    def run(self) -> list[dict[str, Any]]:
        """Train every seed to its end; their summaries, in the trainers' order."""
        for i, t in enumerate(self.trainers):
            t.open_logs(progress=t.s.progress and i == 0)  # one progress bar
        try:
            self._catch_up()
            for t in self.trainers:
                if (t.s.init_actor or t.s.actor_zero_init) and t.global_step == 0 \
                        and not t.evals:
                    t.evaluate()  # the actor it starts from: the first candidate of the best
            summaries: dict[int, dict[str, Any]] = {}
            done = [t for t in self.trainers if t.global_step >= t.s.steps]
            for t in done:
                t.stop_reason = f'{t.s.steps} steps done'
                summaries[id(t)] = t.finish()
            self._rebatch([t for t in self.trainers if t not in done])
            while self.active:
                for t in self.active:
                    t.step_robots()
                self.learn()
                leaving = []
                for t in self.active:
                    if t.periodic():
                        leaving.append(t)
                    elif t.global_step >= t.s.steps:
                        t.stop_reason = f'{t.s.steps} steps done'
                        leaving.append(t)
                if leaving:  # they finish now, on their lone learners; the rest go on
                    self._rebatch([t for t in self.active if t not in leaving])
                    for t in leaving:
                        summaries[id(t)] = t.finish()
            return [summaries[id(t)] for t in self.trainers]
        finally:
            self._unbatch()
            for t in self.trainers:
                t.close_logs()


def _recipe(s: TrainSettings) -> dict[str, Any]:
    d = s.to_dict()
    for k in PER_SEED:
        d.pop(k, None)
    return d
