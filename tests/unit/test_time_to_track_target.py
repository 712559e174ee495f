"""bench/time_to_track.py's verdict: the ratio to the faster SB3 learner at 2 cm, a median
that is the budget (a seed that never arrived) never counted as a result, and ours' own
settings read as settings fields, and the sweep's variants valid recipes."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'bench'))
import defaults_sweep  # noqa: E402
import time_to_track as ttt  # noqa: E402


def _runs(walls_5cm: list[float | None], walls_2cm: list[float | None]) -> dict:
    def hit(w):
        return None if w is None else {'wall_s': w, 'steps': int(w * 1000), 'updates': 1}
    return {str(i): {'evals': [], 'hits': {'0.05': hit(a), '0.02': hit(b)}}
            for i, (a, b) in enumerate(zip(walls_5cm, walls_2cm))}


def _verdict(ours_2cm, ddpg_2cm, td3_2cm, budget=600.0, ours_5cm=(10, 10, 10)):
    table = {'ours': _runs(list(ours_5cm), ours_2cm),
             'sb3_ddpg': _runs([100, 100, 100], ddpg_2cm),
             'sb3_td3': _runs([200, 200, 200], td3_2cm)}
    return ttt.target(ttt.summarize(table, budget))


def test_ten_times_the_faster_learner_to_2_cm_meets_the_target():
    v = _verdict([20, 24, 50], [240, 269, 283], [330, 340, 480])
    assert v['at'] == 'rmse<=0.02m' and v['measured']['rmse<=0.02m'] == pytest.approx(269 / 24)
    assert v['met'] and not v['lower_bound']


def test_the_faster_peer_sets_the_ratio_and_nine_times_is_short():
    # TD3 is the faster peer here: 216 / 24 = 9x
    v = _verdict([20, 24, 50], [300, 310, 320], [200, 216, 230])
    assert v['measured']['rmse<=0.02m'] == pytest.approx(9.0)
    assert not v['met']


def test_the_5_cm_ratio_is_reported_but_does_not_decide():
    v = _verdict([20, 24, 50], [240, 269, 283], [330, 340, 480], ours_5cm=(30, 30, 30))
    assert v['measured']['rmse<=0.05m'] == pytest.approx(100 / 30) and v['met']


def test_a_median_that_is_the_budget_is_a_lower_bound_not_a_result():
    # two of three SB3 seeds never arrive: their median is the budget, the ratio only a bound
    v = _verdict([20, 24, 50], [None, 269, None], [None, None, 480])
    assert v['lower_bound'] and not v['met']
    assert v['measured']['rmse<=0.02m'] == pytest.approx(600 / 24)
    # nor may ours be the budget
    assert _verdict([None, None, 50], [None, None, None], [None, None, None])['lower_bound']


def test_overrides_are_settings_fields_with_their_types():
    assert ttt.parse_overrides(['gamma=0.98', 'envs=16']) == {'gamma': 0.98, 'envs': 16}
    with pytest.raises(SystemExit, match='TrainSettings field'):
        ttt.parse_overrides(['gama=0.98'])


def test_every_sweep_variant_is_a_valid_recipe_and_the_default_sweep_is_unchanged():
    from omni_ddpg_agent.training.settings import TrainSettings
    for fields in defaults_sweep.VARIANTS.values():
        TrainSettings(task='circle', **fields).validate()
    assert set(defaults_sweep.DEFAULT_SWEEP) <= set(defaults_sweep.VARIANTS)
    assert defaults_sweep.VARIANTS[defaults_sweep.DEFAULT_SWEEP[0]] == {}


@pytest.mark.parametrize('walls, bound', [
    ([20, 30, None], False), ([20, None, None], True),  # three seeds: the second decides
    ([20, 30, 40, None, None, None], True),  # six: the mean of 40 and the budget
    ([20, 30, 40, 50, None, None], False), ([None], True), ([20], False)])
def test_a_median_a_missed_seed_enters_is_a_lower_bound(walls, bound):
    f = ttt.threshold_figures(_runs(walls, walls), '0.02', budget=60.0)
    assert f['median_is_lower_bound'] is bound
    assert f['reached'] == f'{sum(w is not None for w in walls)}/{len(walls)}'


def test_a_pilot_of_some_learners_gives_their_figures_and_no_ratio():
    table = {'sb3_ddpg': _runs([100, 120], [300, None])}
    figures = ttt.summarize(table, 600.0)
    assert figures['rmse<=0.02m']['sb3_ddpg']['reached'] == '1/2'
    assert 'speedup_vs_faster_peer' not in figures['rmse<=0.02m']
    assert ttt.target(figures)['met'] is False
    # ours against one peer: its ratio, but no verdict on the target
    table['ours'] = _runs([10, 12], [20, 30])
    figures = ttt.summarize(table, 600.0)
    assert figures['rmse<=0.02m']['peers'] == ['sb3_ddpg']
    assert figures['rmse<=0.02m']['speedup_vs_faster_peer'] == pytest.approx(450 / 25)
    assert ttt.target(figures) == {'speedup_min': 10.0, 'at': 'rmse<=0.02m', 'met': False,
                                   'why': 'ours and both SB3 learners did not all run'}


def test_a_partial_record_keeps_finished_runs_and_refuses_other_arguments(tmp_path):
    args = {'task': 'random', 'budget_s': 2200.0, 'seeds': [0, 1, 2]}
    record = ttt.PartialRecord(tmp_path / 'run.partial.jsonl', args)
    record.start()
    record.add('sb3_td3', 0, {'hits': {'0.02': None}, 'evals': []})
    record.add('ours', 1, {'hits': {'0.02': {'wall_s': 80.0}}, 'evals': []})
    with record.path.open('a') as f:
        f.write('{"name": "ours", "se')  # a crash while the last line was written
    done = ttt.PartialRecord(record.path, dict(args)).load()
    assert done == {('sb3_td3', 0): {'hits': {'0.02': None}, 'evals': []},
                    ('ours', 1): {'hits': {'0.02': {'wall_s': 80.0}}, 'evals': []}}
    with pytest.raises(SystemExit, match='other arguments'):
        ttt.PartialRecord(record.path, {**args, 'budget_s': 300.0}).load()
    lines = record.path.read_text().splitlines()
    record.path.write_text('\n'.join([lines[0], '{cut', lines[1]]) + '\n')
    with pytest.raises(ValueError):  # damage inside the record is not passed over
        ttt.PartialRecord(record.path, args).load()


def test_run_jobs_runs_none_of_the_jobs_already_done_and_keeps_their_order():
    done = {('b', 0): {'x': 2}, ('a', 1): {'x': 1}}
    calls = []
    table = ttt.run_jobs(None, [('a', 1, 9.0), ('b', 0, 9.0)], 2, done,
                         lambda *job: calls.append(job))
    assert table == {'a': {'1': {'x': 1}}, 'b': {'0': {'x': 2}}} and not calls


def test_a_run_on_other_seeds_never_takes_a_benchmark_runs_name():
    def name(**changed):
        return ttt.results_name(argparse.Namespace(**{
            'task': 'circle', 'set': [], 'ours_set': [], 'sb3': 'ours',
            'learners': list(ttt.LEARNERS), 'seeds': [0, 1, 2], 'quick': False, **changed}))
    assert name() == 'time_to_track'
    assert name(task='random', sb3='zoo', ours_set=['gamma=0.98']) == \
        'time_to_track.random.ours-gamma-0.98.sb3-zoo'
    # a tuning pilot of ours alone on seeds 10-13
    assert name(task='random', learners=['ours'], seeds=[10, 11, 12, 13]) == \
        'time_to_track.random.learners-ours.seeds-10-11-12-13'
    assert name(quick=True, seeds=[5]) == 'time_to_track'  # --quick: seed 0 alone
