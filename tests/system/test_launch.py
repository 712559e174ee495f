"""Set-ups: the launch files, omni-launch, ros_train and omni-demo share one description and
one runner."""

from __future__ import annotations

import ast
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import Probe
from rclpy.node import Node

from omni_ddpg_agent.ros.runner import Runner, build
from omni_ddpg_agent.ros.setups import ARGUMENTS, nodes
from omni_sim.references import make_trajectory

LAUNCH = Path(__file__).resolve().parents[2] / 'ros_ws' / 'src' / 'omni_bringup' / 'launch'


@pytest.mark.parametrize('setup', sorted(ARGUMENTS))
def test_each_launch_file_builds_its_nodes_from_the_shared_description(setup):
    source = (LAUNCH / f'{setup}.launch.py').read_text()
    tree = ast.parse(source)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', '') == 'launch_description']
    assert len(calls) == 1 and calls[0].args[0].value == setup
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                and n.module == 'omni_ddpg_agent.ros.setups' for a in n.names}
    assert imported == {'launch_description'}


def test_set_up_descriptions():
    train = nodes('train', {'train_args': '--steps 10'})
    assert [n.executable for n in train] == ['sim_node', 'reference_node', 'agent_node']
    assert train[0].parameters['lockstep'] and train[2].parameters['mode'] == 'train'
    assert '--task circle --steps 10' == train[2].parameters['train_args']
    run = nodes('run_policy', {'policy': 'computed-torque', 'bag': 'x.mcap'})
    assert run[0].executable == 'recorder_node'  # first, so it hears the first messages
    assert run[1].parameters == {'drive_mode': 'voltage'}
    assert run[3].parameters == {'policy': 'computed-torque'}
    demo = nodes('run_policy', {'task': 'point', 'lockstep': 'true', 'reset_on_start': True})
    # in lockstep the simulator publishes /clock: the others follow it, the simulator not
    assert demo[0].parameters == {'lockstep': True}
    assert demo[1].parameters == {'task': 'point', 'use_sim_time': True}
    # the shipped general tracker by default
    assert demo[2].parameters == {'policy': 'general', 'lockstep': True, 'reset_on_start': True,
                                  'use_sim_time': True}
    assert 'use_sim_time' not in nodes('run_policy', {'lockstep': 'true',
                                                      'use_sim_time': 'false'})[2].parameters
    fig8 = nodes('run_policy', {'task': 'figure8', 'trajectory': '{a: 1.2}'})
    assert fig8[1].parameters == {'task': 'figure8', 'trajectory': '{a: 1.2}'}
    assert nodes('train', {'resume': 'true'})[2].parameters['train_resume'] is True
    with pytest.raises(ValueError, match='lockstep must be true or false'):
        nodes('run_policy', {'lockstep': 'yes'})
    with pytest.raises(ValueError, match='unknown argument'):
        nodes('run_policy', {'polcy': 'pid'})
    with pytest.raises(ValueError, match='bag'):
        nodes('replay', {})


@pytest.mark.parametrize('sig', [pytest.param(signal.SIGINT, id='SIGINT'),
                                 pytest.param(signal.SIGTERM, id='SIGTERM',
                                              marks=pytest.mark.slow)])
def test_omni_launch_runs_a_set_up_in_one_process(tmp_path, sig):
    """Stopped by Ctrl-C or by SIGTERM (``docker stop``, systemd): the same clean end,
    exit 0, no traceback, the bag finished."""
    bag = tmp_path / 'run.mcap'
    proc = subprocess.Popen([sys.executable, '-m', 'omni_ddpg_agent.cli.launch', 'run_policy',
                             'policy:=pid', f'bag:={bag}'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(8.0)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'Error' not in err, err
    from omni_msgs_util.bag import bag_summary
    topics = {t['name']: t['count'] for t in bag_summary(bag)['topics']}
    assert topics['/odom'] > 100 and topics['/wheel_cmd'] > 100 and topics['/reference'] > 100
    assert 'recorder_node, sim_node, reference_node, agent_node' in out


def test_runner_builds_a_set_up_spins_it_and_tears_it_down():
    with Runner('run_policy', {'task': 'point', 'lockstep': True, 'reset_on_start': True},
                extra=[Probe]) as r:
        sim, probe = r.node('sim_node'), r.node('probe')
        assert [n.get_name() for n in r.nodes] == ['sim_node', 'reference_node', 'agent_node',
                                                   'probe']
        assert r.node('reference_node').task == 'point'
        assert r.spin_until(lambda: sim.tick >= 20 and len(probe.refs) >= 20, 20.0)
        context = r.context
    assert r.nodes == [] and not context.ok()


def test_runner_tears_down_after_an_exception():
    with pytest.raises(RuntimeError, match='boom'):
        with Runner('run_policy', {}) as r:
            context, sim = r.context, r.node('sim_node')
            raise RuntimeError('boom')
    assert not context.ok() and r.nodes == []
    with pytest.raises(Exception, match='destruction was requested'):
        sim.get_node_names()
    built = []

    def failing(context) -> Node:
        built.extend(r.nodes)
        raise RuntimeError('no probe')

    r = Runner('run_policy', {}, extra=[failing])
    with pytest.raises(RuntimeError, match='no probe'):
        r.__enter__()
    assert len(built) == 3 and r.nodes == [] and r.context is None
    spec = replace(nodes('run_policy', {})[0], parameters={'rate_hz': 0.0})
    with Runner() as r, pytest.raises(ValueError, match="sim_node: .*'rate_hz'"):
        build(spec, r.context)


def test_ros_train_runs_the_reference_of_its_task(tmp_path):
    """``ros_train --task point`` trains against the point reference (its reference node
    once ran the default circle while the agent learnt the point task). The path is read
    from the run's own bag: its recorder shares the reference node's context, where a
    listener in another one could miss the latched path of a run this short (the
    publisher gone before the two participants discovered each other)."""
    from omni_ddpg_agent.cli import ros_train
    from omni_msgs_util.analysis import load_run

    bag = tmp_path / 'run.mcap'
    assert ros_train.main(['--task', 'point', '--steps', '300', '--out', str(tmp_path / 'run'),
                           '--bag', str(bag)]) == 0
    paths = load_run(bag)['reference_paths']
    assert paths, 'no /reference_path in the bag of the run'
    np.testing.assert_allclose(paths[-1][1], make_trajectory('point').path(100)[:, :2],
                               atol=1e-9)


def test_every_set_up_argument_is_described():
    from omni_ddpg_agent.ros.setups import DESCRIPTIONS
    for setup, args in ARGUMENTS.items():
        for name in args:
            assert len(DESCRIPTIONS.get(name, '')) > 10, (setup, name)


def test_params_file_gives_each_node_its_section_and_the_set_up_wins(tmp_path):
    shipped = Path(__file__).resolve().parents[2] / 'ros_ws' / 'src'
    own = tmp_path / 'site.yaml'
    own.write_text('/**:\n  ros__parameters:\n    stale_timeout: 0.4\n'
                   'sim_node:\n  ros__parameters:\n    cmd_timeout: 0.3\n    lockstep: false\n')
    files = ','.join([str(shipped / 'omni_sim' / 'config' / 'sim.yaml'), str(own)])
    with Runner('run_policy', {'params_file': files, 'lockstep': 'true', 'policy': 'pid'}) as r:
        sim, agent = r.node('sim_node'), r.node('agent_node')
        assert sim.cmd_timeout == 0.3 and agent.stale_timeout == 0.4
        assert sim.lockstep  # the set-up's own value on top of the file's
        assert r.node('reference_node').get_parameter('use_sim_time').value
    with pytest.raises(ValueError, match='no such file'):
        with Runner('run_policy', {'params_file': str(tmp_path / 'none.yaml')}):
            pass
    bad = tmp_path / 'bad.yaml'
    bad.write_text('sim_node:\n  ros__parameters:\n    cmd_timout: 0.3\n')
    with pytest.raises(ValueError, match=r"sim_node: .*unknown parameter\(s\) \['cmd_timout'\]"):
        with Runner('run_policy', {'params_file': str(bad)}):
            pass


@pytest.mark.slow  # training over topics is in make test (test_fleet)
def test_agent_node_in_train_mode_exits_when_training_is_done(tmp_path):
    """What lets ``ros2 launch ... train.launch.py`` end: the agent's process exits 0 when
    its training is done (the launch's OnProcessExit handler then shuts it down)."""
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    base = [sys.executable, '-m']
    others = [subprocess.Popen(base + ['omni_sim.sim_node', '--ros-args', '-p', 'lockstep:=true'],
                               env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT),
              subprocess.Popen(base + ['omni_sim.reference_node'], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)]
    try:
        agent = subprocess.run(
            base + ['omni_ddpg_agent.ros.agent_node', '--ros-args', '-p', 'mode:=train',
                    '-p', 'lockstep:=true', '-p', 'train_args:=--task circle --steps 300',
                    '-p', f'train_out:={tmp_path / "run"}'],
            env=env, capture_output=True, text=True, timeout=240)
    finally:
        for p in others:
            p.terminate()
            p.wait(timeout=30)
    assert agent.returncode == 0, agent.stderr[-2000:]
    assert (tmp_path / 'run').is_dir()
    assert all(p.returncode == 0 for p in others)
