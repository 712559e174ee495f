"""Every node that takes input from the graph, bounded under a flood of hostile input
from another process: sim_node (below), and reference_node, agent_node and recorder_node
(`test_every_node_with_graph_input_stays_bounded_under_a_hostile_flood`; their messages in
``bench/flood_publisher.py``, their figures in the README's Reliability section).

sim_node runs at 50 Hz in a process of its own (``python -m omni_sim.sim_node``); a second
process (``bench/flood_publisher.py``, seed 1) publishes as fast as one Python publisher
goes, reliable QoS, keep last 10:

* on ``/wheel_cmd``: 63 % small hostile commands (NaN, +-inf, +-1e308, subnormals, valid
  values, 0 to 20 values, a few with hostile layouts; 55 bytes on average), 5 % of 1,000
  or 100,000 floats (8 kB or 800 kB), 15 % with ``layout.dim`` of 1 to 50 dimensions whose
  labels are 1 to 100,000 characters (1.26 MB on average, up to 2.6 MB);
* on ``/initialpose``: 15 % small hostile poses (NaN, inf, 1e308, subnormals, a zero
  quaternion, a fifth valid; 372 bytes), 2 % with 10,000-character frame ids (10.4 kB);
* a ``~/reset`` call every 500 messages.

What it sends and does (60 s, ``bench/results/flood.json``, 2 cores): 122,983 messages
(2,050/s) of 25.1 GB serialized; on ``/wheel_cmd`` 77,431 small (4.2 MB), 6,156 of
1,000 or 100,000 floats (1.9 GB), 18,459 with long labels (23.2 GB); on ``/initialpose``
18,564 small (6.9 MB), 2,373 with long frame ids (24.6 MB); 245 ``~/reset`` calls. The
node received 845 commands and 826 poses (the keep-last queues dropped the rest) and
refused 283 and 102 of them as oversize; its memory went 180 MB before the flood, 191 MB
after a 10 s warm-up, 201 MB at most (+10.8 MB); 50.0 ticks/s, nothing non-finite. The
node as it was (typed subscriptions, rmw_fastrtps's memory policy; ``bench/flood.py
--baseline typed``) fails this test: 181 MB to 1,319 MB in 20 s (+667 MB after the
warm-up), the memory held by the middleware's sample pools, not by rclpy's conversion
(the size limit alone still grew 181 to 1,124 MB in 30 s).

A third, this one (`bench/flood.py`), samples the node's resident memory every 0.5 s and
listens to ``/odom`` and ``/diagnostics``. After the warm-up the memory grows by at most
20 MB, the node keeps at least 90 % of its 50 ticks a second and this process receives
at least 45 ``/odom`` a second, no ``/odom`` holds
a non-finite value, and the node's counts add up: every message it received was accepted
or rejected for a reason (``oversize``: over ``max_input_bytes``, refused before
conversion), the rest of what was sent was dropped by the keep-last queue, and a valid
``/wheel_cmd`` sent after the flood is taken (the depth-1 command queue may pass none of
the flood's own). `make test-slow`
floods sim_node for 12 s and every node for 60 s, `make soak` for 10 minutes
(``bench/results/flood.json``); ``pytest -s`` prints the figures as JSON.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'bench'))
import flood  # noqa: E402


def check(result: dict) -> None:
    print(json.dumps({k: v for k, v in result.items() if k != 'rss_mb'}
                     | {'rss_mb': {k: v for k, v in result['rss_mb'].items() if k != 'samples'}}))
    rss, counted = result['rss_mb'], result['counted']
    assert result['node_exit'] == 0
    assert rss['growth_after_warmup'] <= flood.RSS_GROWTH_MAX_MB, rss
    assert result['rate_hz'] >= flood.RATE_MIN_FRACTION * 50.0
    assert result['odom']['rate_hz'] >= flood.RATE_MIN_FRACTION * 50.0
    assert result['odom']['received'] > 0 and result['odom']['nonfinite'] == 0
    cmd, pose = counted['wheel_cmd'], counted['initialpose']
    # the depth-1 command queue may let none of the flood's commands through (a slow
    # machine took 0 of 20,091 in 12 s: the large messages' fragments fill it), but the
    # node takes the next valid command after the flood, and the poses got through
    assert 0 <= cmd['received'] <= cmd['sent'] and 0 < pose['received'] <= pose['sent']
    assert result['after_flood']['accepted'] >= 1, result['after_flood']
    assert cmd['received'] == cmd['accepted'] + sum(
        cmd[f'rejected_{r}'] for r in ('wrong_length', 'non_finite', 'oversize', 'malformed'))
    # at depth 1 (commands) only a few of the flood's commands get through, and which
    # kinds depends on the load: each refusal is tested one by one in tests/ros/test_nodes.py
    assert pose['received'] == pose['accepted'] + pose['non_finite'] + pose['wrong_frame'] \
        + pose['oversize'] + pose['malformed']
    assert pose['oversize'] > 0 and pose['non_finite'] > 0
    assert counted['reset']['served'] <= counted['reset']['calls']
    assert counted['reset']['calls'] > 0


@pytest.mark.parametrize('seconds, warmup', [
    pytest.param(12.0, 4.0, marks=pytest.mark.slow, id='12s'),
    pytest.param(60.0, 10.0, marks=pytest.mark.slow, id='60s')])
def test_sim_node_memory_stays_bounded_under_a_hostile_flood(seconds, warmup):
    check(flood.run(seconds, 'full', seed=1, warmup=warmup))


def check_node(result: dict) -> None:
    """The figures every node's flood must meet: memory, rate, finite output, and counts
    that add up (each input's messages received, refused for size, and dropped by the
    queue, against what was sent)."""
    print(json.dumps({k: v for k, v in result.items() if k != 'rss_mb'}
                     | {'rss_mb': {k: v for k, v in result['rss_mb'].items() if k != 'samples'}}))
    rss, counted, out = result['rss_mb'], result['counted'], result['output']
    assert result['node_exit'] == 0
    assert rss['growth_after_warmup'] <= flood.RSS_GROWTH_MAX_MB, rss
    inputs = {k: v for k, v in counted.items() if isinstance(v, dict) and 'sent' in v}
    assert len(inputs) == 2, counted
    for name, c in inputs.items():
        taken = c.get('received', c.get('recorded'))
        assert 0 < taken <= c['sent'] and c['dropped_by_queue'] == c['sent'] - taken, name
    if out is None:  # the recorder: what it took is in its bag
        assert counted['bag_bytes'] > 1_000_000
        return
    assert result['rate_hz'] >= flood.RATE_MIN_FRACTION * 50.0
    assert out['received'] > 0 and out['nonfinite'] == 0
    assert sum(c['oversize'] for c in inputs.values()) > 0  # large ones refused unconverted
    node = counted['node']
    if result['target'] == 'reference':
        assert out['rate_hz'] >= flood.RATE_MIN_FRACTION * 50.0
        assert node['paths_accepted'] + node['paths_rejected'] <= \
            inputs['path']['received'] - inputs['path']['oversize']
        assert node['paths_rejected'] > 0
    else:  # the agent: hostile inputs refused; what it sent was finite (above)
        assert node['bad_odometry'] > 0 and node['bad_references'] > 0
        assert node['nonfinite_commands'] <= node['commands']


@pytest.mark.slow  # 60 s each; make test floods sim_node (above), to keep it near 10 minutes
@pytest.mark.parametrize('target, seconds, warmup', [
    pytest.param(t, 60.0, 20.0, id=f'{t}-60s') for t in ('reference', 'agent', 'recorder')])
def test_every_node_with_graph_input_stays_bounded_under_a_hostile_flood(target, seconds,
                                                                        warmup):
    """reference_node (``odom``, ``~/path``), agent_node (``odom``, ``reference``) and
    recorder_node (``/wheel_cmd``, ``/initialpose``), each flooded like sim_node (the
    module docstring; ``bench/flood_publisher.py`` gives each target's messages). The
    reference and agent nodes reach their working size about 8 s into the flood (the
    Python objects of the largest messages they accept, torch for the agent's actor) on an
    idle machine, and up to about 20 s in when the other pytest worker loads the cores
    (reference_node measured with one core busy: 161.7 MB at 10 s, 167.7 at 20 s, 174-177
    from 40 s on); the 10-minute soak (``make soak``) shows the level stays there. Growth
    is counted from 20 s on, over the last 40 s."""
    check_node(flood.run(seconds, 'full', seed=1, warmup=warmup, target=target))
