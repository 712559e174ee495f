"""studies/realistic_learners.py, studies/nodes_vs_protocol.py and
studies/fine_tune_chain.py: what they collect is what the runs wrote."""

from __future__ import annotations

import json

import pytest
from train_helpers import tiny

from omni_ddpg_agent.training.trainer import Trainer
from studies import fine_tune_chain, nodes_vs_protocol, realistic_learners


def test_the_learners_study_reads_each_curve_against_its_step_0_base(tmp_path, monkeypatch):
    monkeypatch.setattr(realistic_learners, 'RUNS', tmp_path / 'runs')
    monkeypatch.setattr(realistic_learners, 'RECIPES',
                        {'tiny': ('a tiny zero-start residual', ['--actor-zero-init'])})
    with pytest.raises(SystemExit, match='missing; run without --collect'):
        realistic_learners.collect(['tiny'])
    Trainer(tiny(residual='pid', residual_scale=0.05, actor_zero_init=True),
            tmp_path / 'runs' / 'tiny').run()
    evals = [json.loads(line) for line in
             (tmp_path / 'runs' / 'tiny' / 'eval.jsonl').read_text().splitlines()]
    assert realistic_learners.main(['--collect', '--out', str(tmp_path / 'out')]) == 0
    record = json.loads((tmp_path / 'out' / 'learners.json').read_text())
    got = record['learners']['tiny']
    assert got['base_alone_m'] == evals[0]['rmse_m'] and evals[0]['step'] == 0
    assert got['best_m'] == min(e['rmse_m'] for e in evals) <= got['base_alone_m']
    assert got['last_over_base'] == evals[-1]['rmse_m'] / evals[0]['rmse_m']
    assert [c['step'] for c in got['curve']] == [e['step'] for e in evals]
    assert '--actor-zero-init' in got['command'] and '--plant-family both' in got['command']
    table = (tmp_path / 'out' / 'learners.md').read_text()
    assert f'| tiny | {100 * evals[0]["rmse_m"]:.3f} |' in table
    # --only adds a recipe's curve and keeps the others' from the record
    monkeypatch.setitem(realistic_learners.RECIPES, 'tiny-n3', ('with 3-step returns',
                                                                ['--n-step', '3']))
    with pytest.raises(SystemExit, match='missing; --only adds to an earlier record'):
        realistic_learners.main(['--collect', '--only', 'tiny', '--out', str(tmp_path / 'none')])
    Trainer(tiny(residual='pid', residual_scale=0.05, actor_zero_init=True, n_step=3),
            tmp_path / 'runs' / 'tiny-n3').run()
    assert realistic_learners.main(['--collect', '--only', 'tiny-n3',
                                    '--out', str(tmp_path / 'out')]) == 0
    both = json.loads((tmp_path / 'out' / 'learners.json').read_text())
    assert both['learners']['tiny'] == got and '--n-step 3' in both['learners']['tiny-n3'][
        'command']
    assert both['learners']['tiny-n3']['curve'] != got['curve']


def test_nodes_against_the_protocol_on_one_draw_per_base(tmp_path):
    """The tuned PID through the nodes on draw 900000 of each base, beside the shipped
    protocol record's circle episodes of the same draws."""
    assert nodes_vs_protocol.main(['--name', 'pid', '--draws', '1',
                                   '--out', str(tmp_path)]) == 0
    record = json.loads((tmp_path / 'pid.json').read_text())
    rows = nodes_vs_protocol.protocol_rows('pid')
    assert [(e['base'], e['plant_seed']) for e in record['episodes']] == \
        [('paper', 900000), ('plausible', 900000)]
    for e in record['episodes']:
        assert e['protocol_rmse_m'] == rows[e['base'], e['plant_seed']]['rmse_m']
        assert 0.0005 < e['nodes_rmse_m'] < 0.05  # tracking, not a stalled or lost loop
        assert e['ratio'] == e['nodes_rmse_m'] / e['protocol_rmse_m']
    for base in ('paper', 'plausible', 'all'):
        r = record[base]
        assert r['within_10_percent'] == (abs(r['ratio'] - 1.0) <= 0.1)


def test_the_fine_tune_chain_runs_from_a_bag_to_three_evaluations(tmp_path, monkeypatch):
    monkeypatch.setattr(fine_tune_chain, 'FINE_TUNE',
                        ['--actor-warmup', '20', '--steps', '400', '--eval-every', '200',
                         '--checkpoint-every', '400', '--seed', '0'])
    Trainer(tiny(task='random', plant_family='plausible', residual='pid', residual_scale=0.05,
                 envs=2, steps=400, learning_starts=200, eval_every=400, episode_length=2.0),
            tmp_path / 'start').run()
    start = tmp_path / 'start' / 'actor.pt'
    with pytest.raises(SystemExit, match='no such actor'):
        fine_tune_chain.main(['--start', str(tmp_path / 'none.pt')])
    assert fine_tune_chain.main(['--start', str(start), '--work', str(tmp_path / 'work'),
                                 '--out', str(tmp_path / 'out')]) == 0
    record = json.loads((tmp_path / 'out' / 'chain.json').read_text())
    assert set(record['controllers']) == {'base alone (--base-only)', 'start actor',
                                          'fine-tuned actor'}
    for e in record['controllers'].values():
        assert len(e['per_entry_m']) == 12  # the suite, on the robot's draw
        lo, hi = e['median_ci_m']
        assert lo <= e['median_m'] <= hi
    assert record['fine_tune_evals_on_fitted_model'][0]['step'] == 0
    tuned = json.loads((tmp_path / 'work' / 'tuned' / 'settings.json').read_text())
    assert tuned['plant_file'] == str(tmp_path / 'work' / 'fit' / 'plant.yaml')
    assert tuned['init_actor'] == str(start)
