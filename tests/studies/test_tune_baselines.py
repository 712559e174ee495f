"""studies/tune_baselines.py and studies/protocol_table.py: the same seeded budget for every
baseline on training seeds only, and the bars of the learned controller computed from the
protocol's records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omni_ddpg_agent.evaluation.realistic import summary
from omni_ddpg_agent.evaluation.suite import EVAL_SEED_MIN
from omni_sim.realistic.effects import PLANT_TRAIN_SEED_END
from studies import protocol_table, tune_baselines


def test_every_baseline_gets_the_same_seeded_budget_within_its_ranges():
    for name, space in tune_baselines.SPACES.items():
        first = tune_baselines.candidates(name, 16)
        assert first == tune_baselines.candidates(name, 16)  # seeded
        assert len(first) == 16 and len({json.dumps(c, sort_keys=True) for c in first}) == 16
        assert first[0] == {**space['fixed'], **space.get('defaults', {})}
        for gains in first[1:]:
            for key, spec in space['search'].items():
                if isinstance(spec[-1], str):
                    assert spec[0] <= gains[key] <= spec[1]
                else:
                    assert gains[key] in spec


def test_the_tuning_set_is_made_of_training_seeds():
    assert tune_baselines.TUNE_SEED_START + tune_baselines.TUNE_DRAWS <= PLANT_TRAIN_SEED_END
    for ref in tune_baselines.TUNE_REFERENCES:
        assert ref['trajectory'].get('seed', 0) < EVAL_SEED_MIN


def _record(tmp_path, name, values):
    folder = tmp_path / protocol_table._slug(name)
    folder.mkdir()
    policy, base_only, _ = protocol_table.CONTROLLERS[name]
    (folder / 'protocol.json').write_text(json.dumps({
        'policy': policy, 'base_only': base_only, 'not_run': {}, 'label': name,
        'plant_sets': {'realistic paper': {'rmse_m_summary': summary(values),
                                           'rmse_m': list(values)}}}))


def test_the_bars_come_from_the_best_baseline_and_the_oracle(tmp_path):
    spread = np.linspace(0.0, 0.001, 40)
    _record(tmp_path, 'pid', 0.006 + spread)
    _record(tmp_path, 'mpc', 0.005 + spread)
    _record(tmp_path, 'mpc-oracle', 0.001 + spread)
    _record(tmp_path, 'its base alone', 0.0065 + spread)
    _record(tmp_path, 'general tracker', 0.0045 + spread)
    _record(tmp_path, 'mpc-truestate', 0.0006 + spread)  # a half of the oracle, below it
    _record(tmp_path, 'mpc-truemodel', 0.0049 + spread)
    row = protocol_table.collect(tmp_path)['analysis']['realistic paper']
    assert row['best_baseline'] == 'mpc'  # neither the oracle nor its halves are deployable
    assert row['bar_median_m'] == np.median(0.005 + spread) - 0.5 * 0.004
    assert row['floor'] == 'mpc-truestate'
    assert row['bar_from_floor_m'] == pytest.approx(np.median(0.005 + spread) - 0.5 * 0.0044)
    assert set(row['learned']) == {'general tracker'}
    assert not row['learned']['general tracker']['floor_bar_met']
    learned = row['learned']['general tracker']
    assert not learned['median_bar_met']  # 0.5 mm better than MPC: a tie, and not the bar
    assert learned['verdicts']['mpc'] == 'tie' and learned['verdicts']['pid'] == 'better'
    assert learned['own_base_ratio'] == np.median(0.0045 + spread) / np.median(0.0065 + spread)
    assert learned['own_base_bar_met']  # 0.71 x its base
    assert learned['p90_no_worse']
