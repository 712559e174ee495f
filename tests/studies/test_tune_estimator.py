"""studies/tune_estimator.py: a seeded search on training seeds only, within its ranges,
and a score that is the estimator's error from the truth."""

from __future__ import annotations

import dataclasses
import json

from omni_ddpg_agent.evaluation.suite import EVAL_SEED_MIN
from omni_sim.realistic.effects import PLANT_TRAIN_SEED_END
from omni_sim.realistic.estimator import EkfConfig
from studies import tune_estimator as study


def test_the_search_starts_where_it_says_and_stays_within_its_ranges():
    first = study.candidates(64)
    assert first == study.candidates(64)  # seeded
    assert len(first) == 32 and len({json.dumps(c, sort_keys=True) for c in first}) == 32
    assert first[0] == study.START and set(study.START) == set(study.SPACE)
    assert set(study.HAND_SET) == set(study.SPACE)
    for noises in first[1:]:
        assert all(lo <= noises[k] <= hi for k, (lo, hi) in study.SPACE.items())
    best = dict(first[3], twist_linear_noise=0.0)
    near = study.local(best, 6, seed=0, round_=2)
    assert near == study.local(best, 6, seed=0, round_=2) != study.local(best, 6, 0, 3)
    for noises in near:
        assert noises['twist_linear_noise'] == 0.0  # a knob left off stays off
        assert all(lo <= noises[k] <= hi for k, (lo, hi) in study.SPACE.items() if best[k])
    for noises in first + near:
        dataclasses.replace(EkfConfig(), **noises)  # every setting is a valid config


def test_the_tuning_and_check_sets_are_training_seeds_and_differ():
    assert study.CHECK_SEED_START + study.CHECK_DRAWS <= PLANT_TRAIN_SEED_END
    assert study.CHECK_SEED_START >= study.TUNE_SEED_START + study.TUNE_DRAWS
    seeds = [r['trajectory'].get('seed') for r in study.CHECK_REFERENCES + study.TUNE_REFERENCES]
    assert all(s is None or s < EVAL_SEED_MIN for s in seeds)
    assert not set(map(json.dumps, study.CHECK_REFERENCES)) & set(
        map(json.dumps, study.TUNE_REFERENCES))


def test_the_score_is_the_estimators_error_and_a_worse_filter_scores_worse():
    ref = (study.TUNE_REFERENCES[-1],)
    default = {k: getattr(EkfConfig(), k) for k in study.SPACE}
    good = study.score(default, draws=1, references=ref)
    bad = study.score(dict(default, position_noise=0.03, heading_noise=0.03), draws=1,
                      references=ref)
    assert good['episodes'] == bad['episodes'] == 2  # one draw of each base
    assert 0.0 < good['estimate_median_m'] < bad['estimate_median_m']
    assert good['tracking_median_m'] > 0.0


def test_the_robustness_check_runs_each_controller_on_its_draws(monkeypatch):
    monkeypatch.setattr(study, 'ROBUST_DRAWS', 1)
    row = study.robustness(dict(study.HAND_SET))
    for name in study.ROBUST_CONTROLLERS:
        assert len(row[name]['rmse_m']) == 1
        assert 0.0 < row[name]['median_m'] == row[name]['max_m'] < 0.05  # tracking
