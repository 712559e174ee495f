"""The ROS-free commands as a user meets them, each ``main()`` called in this process:
their help, their output flags, what they write and where, and their errors."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from omni_ddpg_agent.cli import (
    actor,
    evaluate,
    export,
    out_folder,
    pipe_safe,
    report,
    sweep,
    train,
)
from omni_ddpg_agent.training.settings import build_parser

ROOT = Path(__file__).resolve().parents[2]


def _parsers() -> dict[str, argparse.ArgumentParser]:
    """Every ROS-free command's parser (and each subcommand's), by the name a user types."""
    out = {'omni-train': build_parser('omni-train', train.__doc__.split('\n')[0]),
           'omni-eval': evaluate.build_parser(), 'omni-actor': actor.build_parser(),
           'omni-report': report.build_parser()}
    for name in ('omni-actor', 'omni-report'):
        sub = next(a for a in out[name]._actions if isinstance(a, argparse._SubParsersAction))
        out.update({f'{name} {k}': p for k, p in sub.choices.items()})
    return out


PARSERS = _parsers()


@pytest.mark.parametrize('name', sorted(PARSERS))
def test_help_shows_defaults_as_a_user_types_them(name):
    """No Python literal in a help text: ``(128, 128)`` is ``128 128``, ``'circle'`` is
    ``circle``; no pointer to a docstring a user cannot read; a description that is a whole
    sentence, not a line cut out of one."""
    text = PARSERS[name].format_help()
    assert not re.search(r"default: \(|default: '[^']|default: \[", text), text
    assert 'module docstring' not in text and 'see above' not in text
    description = PARSERS[name].description or ''
    if description:
        assert description.count('(') == description.count(')'), description
        assert not re.search(r'\b(with|of|the|and|by|in)$', description), description


def test_help_and_a_bad_flag_answer_without_importing_torch():
    """omni-train, omni-sweep and omni-export import the trainer, ray and the ONNX writer
    (torch, about 2 s) only once their arguments have parsed."""
    code = ('import sys\n'
            'from omni_ddpg_agent.cli import export, sweep, train\n'
            'for main, argv in ((train.main, ["--help"]), (sweep.main, ["--help"]),\n'
            '                   (export.main, ["--help"]), (train.main, ["--no-such-flag"])):\n'
            '    try:\n'
            '        main(argv)\n'
            '    except SystemExit:\n'
            '        pass\n'
            'print("torch" in sys.modules, file=sys.stderr)\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'usage: omni-train' in proc.stdout and 'usage: omni-export' in proc.stdout
    assert 'unrecognized arguments: --no-such-flag' in proc.stderr
    assert proc.stderr.splitlines()[-1] == 'False', proc.stderr


def test_omni_train_shows_each_default_and_the_choices_of_its_named_settings():
    text = PARSERS['omni-train'].format_help()
    assert '--hidden HIDDEN [HIDDEN ...]' in text
    assert '(default: 128 128)' in ' '.join(text.split())
    assert re.search(r'--task \{[a-z0-9_,]*circle[a-z0-9_,]*\}', text)
    for flag, choices in (('--algo', '{ddpg,td3}'), ('--preset', '{paper,default}'),
                          ('--drive', '{velocity,voltage}'), ('--noise', '{gaussian,ou}'),
                          ('--observation', '{error,paper}'),
                          ('--residual', '{none,pid,pd,feedforward}')):
        assert f'{flag} {choices}' in text, flag
    assert '(default: 400000)' in text  # --steps: what the docs must not call 250000
    with pytest.raises(SystemExit):
        PARSERS['omni-train'].parse_args(['--algo', 'sac'])


def test_the_docs_do_not_call_an_explicit_step_count_the_default():
    """README and docs quoted ``--steps 250000 (the defaults)`` against a 400,000 default."""
    default = build_parser('omni-train', '').get_default('steps') or 400_000
    for page in [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]:
        text = page.read_text()
        for m in re.finditer(r'--steps (\d+)\)?\s*\(the defaults?\)', text):
            assert int(m.group(1)) == default, (page.name, m.group(0))


def test_every_out_flag_is_a_folder_and_file_flags_name_their_kind():
    for name, parser in PARSERS.items():
        for action in parser._actions:
            if '--out' in action.option_strings:
                assert action.metavar == 'DIR', name
    for value in ('x.json', 'x.onnx', 'x.png', 'run.pt'):
        with pytest.raises(ValueError, match='the folder the files go into'):
            out_folder('--out', value)
    assert out_folder('--out', 'runs/x') == 'runs/x'


def test_omni_eval_asked_for_json_writes_no_file(tmp_path, monkeypatch, capsys):
    """It wrote eval-pid-circle.png into the current folder on every call (and --suite a
    suite-<policy>/ folder): now it writes only where --out, --record or --png say."""
    monkeypatch.chdir(tmp_path)
    args = ['--policy', 'pid', '--task', 'point', '--episode-length', '4', '--json']
    assert evaluate.main(args) == 0
    assert json.loads(capsys.readouterr().out)['task'] == 'point'
    assert evaluate.main(['--suite', '--policy', 'pid', '--entries', 'point']) == 0
    capsys.readouterr()
    assert list(tmp_path.iterdir()) == []
    assert evaluate.main([*args, '--out', 'run']) == 0
    assert sorted(p.name for p in (tmp_path / 'run').iterdir()) == ['eval.json', 'eval.png']
    record = json.loads((tmp_path / 'run' / 'eval.json').read_text())
    assert record['command'] == 'omni-eval ' + ' '.join([*args, '--out', 'run'])
    assert evaluate.main([*args, '--record', 'r.json', '--png', 'p.png']) == 0
    assert (tmp_path / 'r.json').is_file() and (tmp_path / 'p.png').stat().st_size > 1000
    assert evaluate.main(['--suite', '--policy', 'pid', '--entries', 'point',
                          '--out', 'suite']) == 0
    assert sorted(p.name for p in (tmp_path / 'suite').iterdir()) == \
        ['suite.json', 'suite.md', 'suite.png']


def test_omni_eval_takes_any_trajectory_kind_with_its_parameters(capsys):
    """--task lissajous was refused (choose from 'circle', 'point'), though omni-train takes
    every kind with --trajectory."""
    assert evaluate.main(['--policy', 'pid', '--task', 'lissajous', '--trajectory',
                          '{"ax": 0.8, "ay": 0.4}', '--start', 'reference', '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['task'] == 'lissajous' and result['nominal']['rmse_m'] < 0.02
    for bad, why in ((['--task', 'lissajous', '--trajectory', '{"radius": 1}'],
                      "unknown parameter(s) ['radius'] for 'lissajous'"),
                     (['--task', 'circle', '--trajectory', '[1, 2'], 'not a JSON or YAML')):
        assert evaluate.main(['--policy', 'pid', *bad]) == 2
        assert why in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate.main(['--policy', 'pid', '--task', 'spiral'])


def test_a_text_file_named_pt_is_refused_with_what_it_is(tmp_path, capsys):
    fake = tmp_path / 'actor.pt'
    fake.write_text('not an actor\n')
    assert evaluate.main(['--policy', str(fake)]) == 2
    err = capsys.readouterr().err
    assert 'not a readable torch actor file' in err and ': 101' not in err
    assert export.main([str(fake)]) == 2
    assert 'not a torch file (torch.save writes a zip archive' in capsys.readouterr().err


def test_omni_actor_info_reads_a_record_without_loading_the_network(capsys):
    shipped = ROOT / 'ros_ws' / 'src' / 'omni_ddpg_agent' / 'policies'
    assert actor.main(['info', str(shipped / 'general_ddpg.onnx')]) == 0
    out = capsys.readouterr().out
    assert 'the mean of 3 members' in out and "residual on 'pid'" in out
    assert "drive 'velocity'" in out
    assert actor.main(['info', str(shipped / 'circle_ddpg.pt'), '--json']) == 0
    assert json.loads(capsys.readouterr().out)['task'] == 'circle'
    assert actor.main(['info', str(shipped / 'missing.pt')]) == 2
    assert 'no such file' in capsys.readouterr().err


def test_a_closed_pipe_ends_a_command_quietly(monkeypatch):
    @pipe_safe
    def chatty() -> int:
        raise BrokenPipeError

    import os
    monkeypatch.setattr(os, 'dup2', lambda *a: None)
    assert chatty() == 141


def test_omni_sweep_refuses_a_file_given_as_its_folder(tmp_path, capsys):
    spec = tmp_path / 'sweep.yaml'
    spec.write_text('settings: {task: circle}\n')
    assert sweep.main([str(spec), '--out', str(tmp_path / 'results.json')]) == 2
    assert 'the folder the files go into' in capsys.readouterr().err
