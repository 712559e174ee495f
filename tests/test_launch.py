"""Set-ups: the launch files and omni-launch share one description."""

from __future__ import annotations

import ast
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omni_ddpg_agent.setups import ARGUMENTS, nodes

LAUNCH = Path(__file__).resolve().parents[1] / 'ros_ws' / 'src' / 'omni_ddpg_agent' / 'launch'


@pytest.mark.parametrize('setup', sorted(ARGUMENTS))
def test_each_launch_file_builds_its_nodes_from_the_shared_description(setup):
    source = (LAUNCH / f'{setup}.launch.py').read_text()
    tree = ast.parse(source)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', '') == 'launch_description']
    assert len(calls) == 1 and calls[0].args[0].value == setup
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                and n.module == 'omni_ddpg_agent.setups' for a in n.names}
    assert imported == {'launch_description'}


def test_set_up_descriptions():
    train = nodes('train', {'train_args': '--steps 10'})
    assert [n.executable for n in train] == ['sim_node', 'reference_node', 'agent_node']
    assert train[0].parameters['lockstep'] and train[2].parameters['mode'] == 'train'
    assert '--task circle --steps 10' == train[2].parameters['train_args']
    run = nodes('run_policy', {'policy': 'computed-torque', 'bag': 'x.mcap'})
    assert run[0].parameters == {'drive_mode': 'voltage'}
    assert run[-1].executable == 'recorder_node'
    with pytest.raises(ValueError, match='unknown argument'):
        nodes('run_policy', {'polcy': 'pid'})
    with pytest.raises(ValueError, match='bag'):
        nodes('replay', {})


def test_omni_launch_runs_a_set_up_in_one_process(tmp_path):
    bag = tmp_path / 'run.mcap'
    proc = subprocess.Popen([sys.executable, '-m', 'omni_ddpg_agent.setups', 'run_policy',
                             'policy:=pid', f'bag:={bag}'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(8.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert 'sim_node, reference_node, agent_node, recorder_node' in out
    from omni_msgs_util.bag import bag_summary
    topics = {t['name']: t['count'] for t in bag_summary(bag)['topics']}
    assert topics['/odom'] > 100 and topics['/wheel_cmd'] > 100 and topics['/reference'] > 100
