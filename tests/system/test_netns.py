"""The control loop across two network namespaces joined by a veth pair, made by the test
itself: sim_node in one, reference_node and agent_node in the other, their DDS traffic on
the veth (UDP only, `FASTDDS_BUILTIN_TRANSPORTS=UDPv4`, so shared memory cannot carry it
past the link; discovery on loopback range with the peer named in `ROS_STATIC_PEERS`, so
nothing leaves the machine). Where the kernel has the ``netem`` qdisc, the veth gets 20 +-
10 ms and 5 % loss each way and a 2 s outage (100 % loss): the simulator's watchdog stops
the robot, control resumes, nothing crashes. These machines have no netem (``tc`` answers
"Specified qdisc kind is unknown"): that test is skipped with that reason, and the relay
(`tests/ros/test_impairment.py`) stands in for it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # processes in network namespaces: about 20 s

ROOT = Path(__file__).resolve().parents[2]
PROBE = ROOT / 'tests' / 'tools' / 'netns_probe.py'


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=30)


@pytest.fixture
def netns_pair():
    """Two network namespaces, ``a`` and ``b``, joined by veth ``va`` - ``vb`` with
    addresses 10.231.K.1 and .2 (K from this process: workers never collide); removed
    after. Skipped where namespaces cannot be made (no root, no ``ip``)."""
    if os.geteuid() != 0 or shutil.which('ip') is None:
        pytest.skip('network namespaces need root and iproute2')
    tag = os.getpid() % 200 + 20
    a, b = f'omni{tag}a', f'omni{tag}b'
    net = f'10.231.{tag}'
    made = []
    try:
        for ns in (a, b):
            r = _run('ip', 'netns', 'add', ns)
            if r.returncode:
                pytest.skip(f'cannot make a network namespace: {r.stderr.strip()}')
            made.append(ns)
        for cmd in (('ip', 'link', 'add', f'va{tag}', 'type', 'veth', 'peer', 'name',
                     f'vb{tag}'),
                    ('ip', 'link', 'set', f'va{tag}', 'netns', a),
                    ('ip', 'link', 'set', f'vb{tag}', 'netns', b),
                    ('ip', '-n', a, 'addr', 'add', f'{net}.1/30', 'dev', f'va{tag}'),
                    ('ip', '-n', b, 'addr', 'add', f'{net}.2/30', 'dev', f'vb{tag}'),
                    ('ip', '-n', a, 'link', 'set', f'va{tag}', 'up'),
                    ('ip', '-n', b, 'link', 'set', f'vb{tag}', 'up'),
                    ('ip', '-n', a, 'link', 'set', 'lo', 'up'),
                    ('ip', '-n', b, 'link', 'set', 'lo', 'up')):
            r = _run(*cmd)
            assert r.returncode == 0, (cmd, r.stderr)
        yield {'a': (a, f'va{tag}', f'{net}.1'), 'b': (b, f'vb{tag}', f'{net}.2')}
    finally:
        for ns in made:
            _run('ip', 'netns', 'del', ns)


def _env(peer: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST')}
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_STATIC_PEERS=peer,
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    return env


def _start(ns: str, peer: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(['ip', 'netns', 'exec', ns, sys.executable, *args],
                            env=_env(peer), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _loop(pair, seconds: float, during=None,
          wait: float = 0.0) -> tuple[dict, list[subprocess.Popen]]:
    """sim_node in a, reference_node and agent_node (PID) in b; the probe in a for
    ``seconds`` (from the first odometry, waited for up to ``wait`` s, where given);
    ``during()`` runs while it watches. The probe's report, and the nodes (still running:
    the caller checks and stops them)."""
    (a, _, ip_a), (b, _, ip_b) = pair['a'], pair['b']
    nodes = [_start(a, ip_b, '-m', 'omni_sim.sim_node'),
             _start(b, ip_a, '-m', 'omni_sim.reference_node'),
             _start(b, ip_a, '-m', 'omni_ddpg_agent.ros.agent_node', '--ros-args', '-p',
                    'policy:=pid')]
    probe = _start(a, ip_b, str(PROBE), str(seconds), str(wait))
    if during is not None:
        during()
    out, err = probe.communicate(timeout=seconds + wait + 60)
    assert probe.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1]), nodes


def _stop(nodes: list[subprocess.Popen]) -> list[int | None]:
    alive = [p.poll() for p in nodes]
    for p in nodes:
        p.terminate()
    for p in nodes:
        p.communicate(timeout=30)
    return alive


def test_the_loop_runs_across_network_namespaces(netns_pair):
    """The commands reach the simulator from the other namespace over the veth, and the
    robot tracks: the same loop as on one machine, the wire in between."""
    # 8 s from the first odometry: under load on 2 cores the nodes' start took 5.7 s of a
    # watch that began with them (114 odometry messages)
    report, nodes = _loop(netns_pair, 8.0, wait=60.0)
    assert _stop(nodes) == [None, None, None]  # nothing crashed
    assert report['odometry'] > 200  # 50 Hz, from the first odometry
    assert report['moved_m'] > 0.2, report  # PID drove it along the circle
    assert int(report['sim'].get('wheel_cmd_received', 0)) > 100, report
    # with the link down nothing crosses it: the traffic does go over the veth
    (b, vb, _) = netns_pair['b']
    assert _run('ip', '-n', b, 'link', 'set', vb, 'down').returncode == 0
    report, nodes = _loop(netns_pair, 4.0)
    _stop(nodes)
    assert int(report['sim'].get('wheel_cmd_received', 0)) == 0, report


def _netem(ns: str, dev: str, verb: str, *spec: str) -> subprocess.CompletedProcess:
    return _run('ip', 'netns', 'exec', ns, 'tc', 'qdisc', verb, 'dev', dev, 'root', 'netem',
                *spec)


def test_netem_delay_loss_and_an_outage(netns_pair):
    (a, va, _), (b, vb, _) = netns_pair['a'], netns_pair['b']
    r = _netem(a, va, 'add', 'delay', '20ms', '10ms', 'loss', '5%')
    if r.returncode:
        pytest.skip(f'the kernel has no netem qdisc here (tc: {r.stderr.strip()}); the '
                    'impairment relay stands in for it (tests/ros/test_impairment.py)')
    assert _netem(b, vb, 'add', 'delay', '20ms', '10ms', 'loss', '5%').returncode == 0

    def outage() -> None:
        time.sleep(5.0)
        for ns, dev in ((a, va), (b, vb)):
            assert _netem(ns, dev, 'change', 'loss', '100%').returncode == 0
        time.sleep(2.0)
        for ns, dev in ((a, va), (b, vb)):
            assert _netem(ns, dev, 'change', 'delay', '20ms', '10ms', 'loss', '5%') \
                .returncode == 0

    report, nodes = _loop(netns_pair, 12.0, outage)
    assert _stop(nodes) == [None, None, None]  # nothing crashed
    assert int(report['sim'].get('timeouts', 0)) >= 1, report  # the watchdog stopped it
    assert report['moved_m'] > 0.2, report  # and control resumed
