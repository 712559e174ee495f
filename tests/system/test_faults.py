"""The fault campaign: `make test` kills each trainer once, `make test-slow` five times
(the 10-minute run of the full system is `make soak`)."""

from __future__ import annotations

import csv
import json
import queue
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import params, spin_for

from omni_ddpg_agent.actors.record import PolicyFileError
from omni_ddpg_agent.actors.torch_actor import ActorPolicy, atomic_save, safe_load
from omni_ddpg_agent.ros.agent_node import AgentNode
from omni_sim.reference_node import ReferenceNode
from omni_sim.sim_node import SimNode

HERE = Path(__file__).resolve().parent
POLICIES = HERE.parents[1] / 'ros_ws' / 'src' / 'omni_ddpg_agent' / 'policies'


# --- bad configuration ----------------------------------------------------------------------

@pytest.mark.parametrize('text, expect', [
    ('sim_node:\n  ros__parameters:\n    M: heavy\n', "parameter 'M': expected a number"),
    ('sim_node:\n  ros__parameters:\n    rate_hz: [50]\n', "parameter 'rate_hz'"),
    ('sim_node:\n  ros__parameters:\n    mass: 9.4\n', "unknown parameter(s) ['mass']"),
    ('sim_node:\n  ros__parameters:\n    drive_mode: torque\n', 'drive_mode'),
    ('sim_node: [oops\n', "Couldn't parse params file"),
    (None, 'Error opening YAML file'),
])
def test_bad_config_files_fail_at_start_naming_the_problem(tmp_path, text, expect):
    path = tmp_path / 'sim.yaml'
    if text is not None:
        path.write_text(text)
    proc = subprocess.run([sys.executable, '-m', 'omni_sim.sim_node', '--ros-args',
                           '--params-file', str(path)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert expect in proc.stderr and 'Traceback' not in proc.stderr


def test_an_actor_of_the_wrong_shape_or_layout_is_refused(ros_context, tmp_path):
    d = safe_load(POLICIES / 'circle_ddpg.pt')
    d['hidden'] = [64, 64]
    atomic_save(d, tmp_path / 'wrong_shape.pt')
    with pytest.raises(PolicyFileError, match='do not fit'):
        ActorPolicy(tmp_path / 'wrong_shape.pt')
    d = safe_load(POLICIES / 'circle_ddpg.pt')
    d['observation'] = 'paper'
    atomic_save(d, tmp_path / 'paper_layout.pt')
    with pytest.raises(PolicyFileError, match="'paper' observation"):
        ActorPolicy(tmp_path / 'paper_layout.pt', expect_observation='error')
    # and the node refuses such a file at start-up, naming the parameter
    from omni_msgs_util.parameters import ParameterError
    with pytest.raises(ParameterError, match="parameter 'policy'"):
        AgentNode(context=ros_context, parameter_overrides=params(
            policy=str(tmp_path / 'wrong_shape.pt')))


# --- hostile input at volume ------------------------------------------------------------------

@pytest.mark.slow  # about 7 s; bounded input is in make test (test_nodes, test_bag_fuzz)
def test_ten_thousand_hostile_messages_from_another_process(runner, executor):
    sim, ref, agent = runner.add_setup('run_policy')  # fixed rate, 50 Hz, PID
    proc = subprocess.Popen([sys.executable, str(HERE.parent / 'tools' / 'hostile_publisher.py'),
                             '10000', '7'], stdout=subprocess.PIPE, text=True)
    t0, tick0 = time.monotonic(), sim.tick
    while proc.poll() is None:
        executor.spin_once(timeout_sec=0.01)
        assert np.isfinite(sim.sim.state).all()
    spin_for(executor, 0.5)
    elapsed, ticks = time.monotonic() - t0, sim.tick - tick0
    report = json.loads(proc.stdout.read())
    sent = report['sent']
    counts = sim.filter.counts()
    # Bursts far above the control rate overflow the command queue (depth 1, keep last,
    # as a command topic should: topics.COMMAND), so the simulator sees part of them (951
    # of 10,000 once on a loaded machine): every one it sees is classified, and hostile
    # ones are rejected or clipped.
    assert report['total'] == 10_000
    seen = counts['accepted'] + counts['rejected']
    assert seen >= 200
    assert counts['rejected_non_finite'] > 0 and counts['rejected_wrong_length'] > 0
    assert counts['clipped'] > 0
    assert sim.nonfinite_states == 0 and np.isfinite(sim.sim.state).all()
    # The flood did not starve the control timer (ticks follow wall time). A starved timer
    # falls far behind; the bound leaves room for a loaded machine (0.9 missed by 7 % once
    # with another test suite running on the same 2 cores), since this is no timing test.
    assert ticks >= 0.75 * elapsed * 50
    assert agent.commands > 0  # the agent kept commanding through the storm
    print(json.dumps({'sent': sent, 'sim_counts': counts, 'ticks': ticks,
                      'elapsed_s': elapsed}))


# --- kills ------------------------------------------------------------------------------------

@pytest.mark.parametrize('times, steps', [
    # about 18 s: in make test-slow with the five kills (exact resume in process: test_ddpg)
    pytest.param(1, 6000, id='once', marks=pytest.mark.slow),
    pytest.param(5, 60000, id='five-times', marks=pytest.mark.slow)])
def test_trainer_killed_resumes_and_finishes(tmp_path, times, steps):
    """Each session is killed at a random moment after it wrote a new checkpoint, so the
    test does not depend on how fast training runs."""
    out = tmp_path / 'run'
    base = [sys.executable, '-m', 'omni_ddpg_agent.cli.train', '--task', 'point', '--steps',
            str(steps), '--envs', '4', '--hidden', '32', '32', '--batch-size', '64',
            '--learning-starts', '1000', '--checkpoint-every', '3000', '--eval-every', '2000',
            '--updates-per-step', '0.5', '--no-progress']
    resumed_from, proc, lost = _kill_and_resume(
        base + ['--out', str(out)],
        [sys.executable, '-m', 'omni_ddpg_agent.cli.train', '--resume', str(out)], out, times,
        random.Random(0))
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((out / 'summary.json').read_text())
    print(json.dumps({'kills': len(resumed_from), 'resumed_from_steps': resumed_from,
                      'checkpoint_every': 3000, 'final_steps': summary['steps'],
                      'lost_steps': [s['unsaved_steps'] for s in lost],
                      'lost_updates': [s['unsaved_updates'] for s in lost]}))
    assert len(resumed_from) == times and summary['steps'] == steps
    # what each kill lost, measured (the status the session gave just before its kill):
    # the steps and updates since the checkpoint the next session resumed from
    for status, resumed in zip(lost, resumed_from):
        assert status['checkpoint_step'] == resumed
        assert 0 <= status['unsaved_steps'] == status['step'] - resumed < 3000 + 4
        assert status['unsaved_updates'] >= 0
    assert resumed_from == sorted(set(resumed_from)) and resumed_from[0] > 0  # each further
    # nothing lost and nothing twice in the logs, across the deaths
    expected = list(range(2000, steps + 1, 2000))
    evals = [json.loads(line)['step'] for line in (out / 'eval.jsonl').read_text().splitlines()]
    assert evals == expected
    with open(out / 'scalars.csv') as f:
        rows = [int(r['step']) for r in csv.DictReader(f) if r['tag'] == 'eval/rmse_m']
    assert rows == expected


def _kill_and_resume(cmd: list[str], resume: list[str], out: Path, times: int,
                     rng: random.Random) -> tuple[list[int], subprocess.CompletedProcess,
                                                  list[dict]]:
    """Start ``cmd``; at a random moment (0-1.5 s) after it wrote a new checkpoint in
    ``out``, ask it where it is (SIGUSR1: one JSON status line on stderr), then SIGKILL it
    as soon as it answers; start ``resume``; ``times`` kills in all, then let the last
    session finish. Returns the step of the checkpoint each kill left (every one loads),
    the finished session, and each killed session's last status: what the kill lost."""
    resumed_from: list[int] = []
    statuses: list[dict] = []
    while len(resumed_from) < times:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda p=proc, q=lines: [q.put(x) for x in p.stderr],
                         daemon=True).start()
        deadline = time.monotonic() + 120
        seen = _checkpoint_id(out)
        while proc.poll() is None and _checkpoint_id(out) == seen \
                and time.monotonic() < deadline:
            time.sleep(0.05)  # until this session writes its first checkpoint
        time.sleep(rng.uniform(0.0, 1.5))
        if proc.poll() is not None:
            break
        proc.send_signal(signal.SIGUSR1)
        status = None
        while status is None and proc.poll() is None:
            try:
                line = lines.get(timeout=10.0)
            except queue.Empty:
                break
            if line.startswith('{"omni_train_status"'):
                status = json.loads(line)['omni_train_status']
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert status is not None, 'no status on SIGUSR1'
        statuses.append(status)
        resumed_from.append(_checkpoint_step(out))  # never corrupt: it always loads
        cmd = resume
    return resumed_from, subprocess.run(cmd, capture_output=True, text=True, timeout=600), \
        statuses


def _checkpoint_id(out: Path) -> tuple[int, int] | None:
    """Changes with every checkpoint written (each is a new file renamed into place)."""
    try:
        st = (out / 'checkpoint.pt').stat()
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_mtime_ns


def _checkpoint_step(out: Path) -> int:
    if not (out / 'checkpoint.pt').exists():
        return 0
    return int(safe_load(out / 'checkpoint.pt')['global_step'])


def test_disk_full_while_checkpointing_keeps_the_previous_checkpoint(tmp_path):
    """A file-size limit (RLIMIT_FSIZE) stands in for a full disk."""
    ckpt = tmp_path / 'checkpoint.pt'
    atomic_save({'good': torch.zeros(10)}, ckpt)
    code = (
        'import resource, signal, torch, sys\n'
        'signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n'
        'resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n'
        'from omni_ddpg_agent.actors.torch_actor import atomic_save\n'
        'try:\n'
        f'    atomic_save({{"big": torch.zeros(100000)}}, {str(ckpt)!r})\n'
        'except OSError as err:\n'
        '    print("OSError", err.errno); sys.exit(4)\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 4 and 'OSError' in proc.stdout, proc.stderr
    assert torch.equal(safe_load(ckpt)['good'], torch.zeros(10))
    assert [p.name for p in tmp_path.iterdir()] == ['checkpoint.pt']  # no half file left


def test_agent_stops_commanding_while_the_simulator_is_gone_and_resumes(runner, executor,
                                                                        sim_side):
    runner.add(ReferenceNode(context=runner.context))
    agent = runner.add(AgentNode(context=runner.context))
    sim_ex = sim_side.executor  # the simulator runs on a context of its own
    sim = sim_side.add(SimNode(context=sim_side.context))

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.005)
            sim_ex.spin_once(timeout_sec=0.005)

    spin(1.5)
    acting = agent.commands
    assert acting > 20
    sim_side.remove(sim)  # the simulator dies
    runner.spin_for(0.1)  # what was in flight
    acting = agent.commands
    zeros_before = agent.stale_zeros
    runner.spin_for(1.0)
    assert agent.stale_zeros == zeros_before + 1 and agent.commands == acting
    sim_side.add(SimNode(context=sim_side.context))  # and comes back: the agent resumes
    spin(1.5)
    assert agent.commands > acting + 20


@pytest.mark.slow  # about 6 s; a full disk while checkpointing stays in make test
def test_recorder_on_a_full_disk_stops_with_an_error(ros_context, executor, tmp_path):
    """A file-size limit (RLIMIT_FSIZE) stands in for a full disk during recording."""
    import resource

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    path = tmp_path / 'full.mcap'
    proc = subprocess.Popen([sys.executable, '-m', 'omni_msgs_util.recorder_node', '--ros-args',
                             '-p', f'output:={path}', '-p', 'topics:=[/odom]',
                             '-p', 'chunk_size:=16384'], preexec_fn=limit,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sim = SimNode(context=ros_context)
    executor.add_node(sim)
    deadline = time.monotonic() + 60
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        if proc.poll() is None:  # never leave the recorder running
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, 'the recorder should stop with an error status'
    err = proc.stderr.read()
    assert 'recording stopped' in err and 'File too large' in err
    from omni_msgs_util import bag
    assert len(list(bag.read_messages(path, tolerate_truncation=True))) > 100


@pytest.mark.parametrize('times, steps', [
    pytest.param(1, 2000, id='once', marks=pytest.mark.slow),  # make test kills the trainer
    pytest.param(5, 15000, id='five-times', marks=pytest.mark.slow)])
def test_training_over_topics_killed_resumes_and_finishes(tmp_path, times, steps):
    out = tmp_path / 'ros-run'
    cmd = [sys.executable, '-m', 'omni_ddpg_agent.cli.ros_train', '--out', str(out), '--steps',
           str(steps), '--checkpoint-every', '1000']
    resumed_from, proc, lost = _kill_and_resume(cmd, cmd + ['--resume'], out, times,
                                                random.Random(1))
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads((out / 'ros_train.json').read_text())
    print(json.dumps({'kills': len(resumed_from), 'resumed_from_steps': resumed_from,
                      'checkpoint_every': 1000, 'lost_steps': [s['unsaved_steps'] for s in lost],
                      'lost_updates': [s['unsaved_updates'] for s in lost]}))
    assert len(resumed_from) == times and record['steps'] == steps
    for status, resumed in zip(lost, resumed_from):
        assert status['checkpoint_step'] == resumed
        assert 0 <= status['unsaved_steps'] == status['step'] - resumed < 1000 + 1
    assert resumed_from == sorted(set(resumed_from)) and resumed_from[0] > 0  # each further
