"""sim_node under a flood of hostile input from another process: its resident memory, its
rate, what it published, and what it counted against what the flood sent.

    python bench/flood.py [--quick] [--seconds 60] [--mix full|small|large] [--seed 1]
                          [--param NAME:=VALUE ...] [--baseline typed] [--label NAME]

Three processes: sim_node at 50 Hz (fixed rate, ``python -m omni_sim.sim_node``), the
flood (``bench/flood_publisher.py``, whose docstring gives the mix) and this one, which
listens to ``/odom`` and ``/diagnostics`` and samples the node's VmRSS
(``/proc/PID/status``) every 0.5 s. Growth is counted from the end of the warm-up
(``--warmup``, 10 s into the flood) to the largest sample after it. The rates, between
the first and the last diagnostics of the flood: the node's ticks over the wall time
(ticks follow wall time; a stalled timer drops its backlog past 10 periods) and the
``/odom`` messages received here (a reset publishes one too); ``/odom`` messages with a
non-finite value are counted. ``--baseline typed`` runs the node as
it was before the bounds, for comparison: typed subscriptions of the same depth instead
of `BoundedInput`, and without `bound_middleware_memory` (``--env`` can still set a Fast
DDS profile); ``--param`` passes node parameters (``max_input_bytes:=1``
refuses every message unconverted). Results: ``bench/results/flood[.LABEL].json``
(``.quick.json`` with ``--quick``: 20 s).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import versions, write  # noqa: E402

RSS_GROWTH_MAX_MB = 20.0
RATE_MIN_FRACTION = 0.9  # of the 50 Hz ticks over the flood

# The node as it was before the bounds: typed subscriptions (same topics, same QoS), every
# message converted by rclpy (the counts as BoundedInput keeps them), and rmw_fastrtps's
# own memory policy (no bound_middleware_memory).
TYPED_BASELINE = """
import sys
import omni_sim.sim_node as m
from omni_msgs_util import node_tools


class TypedInput(node_tools.BoundedInput):
    def __init__(self, node, msg_type, topic, callback, qos, max_bytes=0, on_refused=None):
        self.callback, self.max_bytes, self.on_refused = callback, max_bytes, on_refused
        self.received = self.oversize = self.malformed = self.largest_bytes = 0
        self.subscription = node.create_subscription(msg_type, topic, self._on_msg, qos)

    def _on_msg(self, msg):
        self.received += 1
        self.callback(msg)


m.BoundedInput = TypedInput
node_tools.bound_middleware_memory = lambda: False
raise SystemExit(m.main())
"""


def vm_rss_mb(pid: int) -> float | None:
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def run(seconds: float, mix: str = 'full', seed: int = 1, warmup: float = 10.0,
        node_params: tuple[str, ...] = (), baseline: str | None = None,
        env: dict[str, str] | None = None, flood_args: tuple[str, ...] = ()) -> dict:
    """One flood against a fresh sim_node; the figures as a dict (see the module doc)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message

    from omni_msgs_util import topics

    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randrange(100, 200)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    flood_env = dict(os.environ)
    node_env = {**os.environ, **(env or {})}  # env: for the node only
    ros_args = ['--ros-args'] + [a for p in node_params for a in ('-p', p)]
    node_cmd = ([sys.executable, '-c', TYPED_BASELINE] if baseline == 'typed'
                else [sys.executable, '-m', 'omni_sim.sim_node'])
    logs = tempfile.TemporaryDirectory()
    node_log = open(Path(logs.name) / 'node.log', 'w+')  # noqa: SIM115 (closed below)
    flood_log = open(Path(logs.name) / 'flood.log', 'w+')  # noqa: SIM115

    def tail(f) -> str:
        f.flush()
        f.seek(0)
        return f.read()[-2000:]

    node = subprocess.Popen(node_cmd + ros_args, env=node_env, stdout=node_log,
                            stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    mon = rclpy.create_node('flood_monitor', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(mon)
    odom = {'received': 0, 'nonfinite': 0, 'times': []}
    diags: list[tuple[float, dict[str, int]]] = []

    def on_odom(data: bytes) -> None:
        msg = deserialize_message(data, Odometry)
        p, t = msg.pose.pose, msg.twist.twist
        values = (p.position.x, p.position.y, p.orientation.z, p.orientation.w,
                  t.linear.x, t.linear.y, t.angular.z)
        odom['received'] += 1
        odom['times'].append(time.monotonic())
        if not all(math.isfinite(v) for v in values):
            odom['nonfinite'] += 1

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.startswith('sim_node'):
                diags.append((time.monotonic(), {kv.key: int(kv.value) for kv in s.values}))

    mon.create_subscription(Odometry, topics.ODOM, on_odom, topics.reliable(100), raw=True)
    mon.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, topics.reliable(100))
    rss: list[tuple[float, float]] = []
    flood = None
    try:
        end = time.monotonic() + 30.0
        while not odom['received'] and time.monotonic() < end and node.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        if not odom['received']:
            raise RuntimeError(f'sim_node did not start: {tail(node_log)}')
        t_quiet = time.monotonic() + 2.0
        while time.monotonic() < t_quiet:
            executor.spin_once(timeout_sec=0.05)
        rss_start = vm_rss_mb(node.pid)
        diag_base = diags[-1][1] if diags else {}
        flood = subprocess.Popen([sys.executable, str(HERE / 'flood_publisher.py'),
                                  '--seconds', str(seconds), '--mix', mix, '--seed', str(seed),
                                  *flood_args],
                                 env=flood_env, stdout=subprocess.PIPE, stderr=flood_log,
                                 text=True)
        t0 = None  # the flood's start: the diagnostics before the first one that counts it
        next_sample = time.monotonic()
        while flood.poll() is None:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if t0 is None and len(diags) > 1 and (
                    diags[-1][1].get('wheel_cmd_received', 0)
                    + diags[-1][1].get('initialpose_received', 0) > 0):
                t0 = diags[-2][0]
            if now >= next_sample:
                rss.append((now, vm_rss_mb(node.pid) or 0.0))
                next_sample += 0.5
            if node.poll() is not None:
                raise RuntimeError(f'sim_node died: {tail(node_log)}')
        t_end = time.monotonic()
        drain = t_end + 2.5  # the diagnostics after the flood (1 Hz)
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.05)
        rss_after = vm_rss_mb(node.pid)
        out = flood.stdout.read().strip().splitlines()
        if flood.returncode != 0 or not out:
            raise RuntimeError(f'the flood failed: {tail(flood_log)}')
        report = json.loads(out[-1])
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
        node.send_signal(signal.SIGINT)
        try:
            node.wait(10)
        except subprocess.TimeoutExpired:
            node.kill()
        executor.shutdown()
        mon.destroy_node()
        rclpy.try_shutdown(context=context)
        node_log.close()
        flood_log.close()
        logs.cleanup()
    t0 = t0 if t0 is not None else t_end - report['wall_s']
    in_flood = [(t, c) for t, c in diags if t0 <= t <= t_end]
    final = diags[-1][1] if diags else {}
    first, last = in_flood[0], in_flood[-1]

    # the tick count follows wall time (a reset takes the next tick); a stalled timer drops
    # its backlog past 10 periods, so ticks fall behind
    rate_hz = (last[1]['ticks'] - first[1]['ticks']) / (last[0] - first[0])
    in_window = [t for t in odom['times'] if first[0] <= t <= last[0]]
    odom_rate_hz = len(in_window) / (last[0] - first[0])
    after_warm = [(t, r) for t, r in rss if t >= t0 + warmup]
    warm_rss = after_warm[0][1] if after_warm else None
    growth = max(r for _, r in after_warm) - warm_rss if after_warm else None
    gaps = [b - a for a, b in zip(odom['times'], odom['times'][1:]) if a >= t0]
    sent = report['sent']
    cmd_sent = sum(sent.get(k, 0) for k in ('small', 'floats', 'strings'))
    pose_sent = sum(sent.get(k, 0) for k in ('pose', 'pose_frame'))
    def delta(key: str) -> int:
        return final.get(key, 0) - diag_base.get(key, 0)

    counted = {
        'wheel_cmd': {'sent': cmd_sent, 'received': delta('wheel_cmd_received'),
                      'accepted': delta('accepted'), 'clipped': delta('clipped'),
                      **{f'rejected_{r}': delta(f'rejected_{r}')
                         for r in ('wrong_length', 'non_finite', 'oversize', 'malformed')},
                      'dropped_by_queue': cmd_sent - delta('wheel_cmd_received')},
        'initialpose': {'sent': pose_sent, 'received': delta('initialpose_received'),
                        **{k: delta(f'initialpose_{k}')
                           for k in ('accepted', 'non_finite', 'oversize', 'malformed')},
                        'dropped_by_queue': pose_sent - delta('initialpose_received')},
        'reset': {'calls': report['service_calls'], 'served': delta('resets'),
                  'replies_received': report['service_replies']},
    }
    return {
        'mix': mix, 'seed': seed, 'seconds': seconds, 'warmup_s': warmup,
        'baseline': baseline or 'bounded', 'node_params': list(node_params),
        'flood_args': list(flood_args),
        'env': {k: v for k, v in (env or {}).items() if k.startswith(('FAST', 'RMW', 'MALLOC'))},
        'flood': report,
        'rss_mb': {'before_flood': rss_start, 'after_warmup': warm_rss,
                   'max': max(r for _, r in rss) if rss else None,
                   'end_of_flood': rss[-1][1] if rss else None, 'after': rss_after,
                   'growth_after_warmup': growth, 'bound': RSS_GROWTH_MAX_MB,
                   'samples': [(round(t - t0, 1), round(r, 1)) for t, r in rss]},
        'rate_hz': rate_hz, 'rate_window_s': last[0] - first[0],
        'odom': {'received': odom['received'], 'rate_hz': odom_rate_hz,
                 'nonfinite': odom['nonfinite'], 'max_gap_s': max(gaps) if gaps else None},
        'counted': counted,
        'node_exit': node.returncode,
        'met': bool(growth is not None and growth <= RSS_GROWTH_MAX_MB
                    and min(rate_hz, odom_rate_hz) >= RATE_MIN_FRACTION * 50.0
                    and odom['nonfinite'] == 0),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='20 s, results in *.quick.json')
    ap.add_argument('--seconds', type=float, default=None, help='60 (20 with --quick)')
    ap.add_argument('--warmup', type=float, default=10.0)
    ap.add_argument('--mix', choices=('full', 'small', 'large'), default='full')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--param', action='append', default=[], help='NAME:=VALUE for sim_node')
    ap.add_argument('--env', action='append', default=[], help='NAME=VALUE for sim_node')
    ap.add_argument('--baseline', choices=('typed',), default=None)
    ap.add_argument('--flood-arg', action='append', default=[],
                    help='passed to flood_publisher.py (e.g. --flood-arg=--depth=1000)')
    ap.add_argument('--label', default=None, help='results in flood.LABEL.json')
    args = ap.parse_args()
    seconds = args.seconds or (20.0 if args.quick else 60.0)
    env = dict(e.split('=', 1) for e in args.env)
    result = run(seconds, args.mix, args.seed, min(args.warmup, seconds / 2),
                 tuple(args.param), args.baseline, env, tuple(args.flood_arg))
    write('flood' + (f'.{args.label}' if args.label else ''), {
        'description': 'sim_node under a flood of hostile input: memory, rate, counts',
        'versions': versions('ros-jazzy-rclpy'), **result}, args.quick)


if __name__ == '__main__':
    main()
