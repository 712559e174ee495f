"""A node under a flood of hostile input from another process: its resident memory, its
rate, what it published, and what it counted against what the flood sent.

    python bench/flood.py [--target sim|reference|agent|recorder] [--quick] [--seconds 60]
                          [--mix full|small|large] [--seed 1] [--param NAME:=VALUE ...]
                          [--baseline typed] [--label NAME]

Three processes: the node (`TARGETS`; sim_node at 50 Hz, fixed rate, by default), the
flood (``bench/flood_publisher.py --target``, whose docstring gives the mix) and this one,
which listens to what the node publishes (``/odom``, ``/reference``, ``/wheel_cmd``; the
recorder's counts come from its bag) and ``/diagnostics``, and samples the node's VmRSS
(``/proc/PID/status``) every 0.5 s. Growth is counted from the end of the warm-up
(``--warmup``, 10 s into the flood) to the largest sample after it. The rates, between
the first and the last diagnostics of the flood: the node's ticks over the wall time
(ticks follow wall time; a stalled timer drops its backlog past 10 periods) and the
``/odom`` messages received here (a reset publishes one too); ``/odom`` messages with a
non-finite value are counted. ``--baseline typed`` runs the node as
it was before the bounds, for comparison: typed subscriptions of the same depth instead
of `BoundedInput`, and without `bound_middleware_memory` (``--env`` can still set a Fast
DDS profile); ``--param`` passes node parameters (``max_input_bytes:=1``
refuses every message unconverted). Results: ``bench/results/flood[.LABEL].json``, the
label defaulting to the target other than sim (``.quick.json`` with ``--quick``: 20 s).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import shutil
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
RECORDER_BYTES_PER_S = 40e6  # what the recorder's flood puts in its bag, with a margin

# The node as it was before the bounds: typed subscriptions (same topics, same QoS), every
# message converted by rclpy (the counts as BoundedInput keeps them), and rmw_fastrtps's
# own memory policy (no bound_middleware_memory).
TYPED_BASELINE = """
import sys
import omni_sim.sim_node as m
from omni_msgs_util import bounded_input, node_main


class TypedInput(bounded_input.BoundedInput):
    def __init__(self, node, msg_type, topic, callback, qos, max_bytes=0, on_refused=None):
        self.callback, self.max_bytes, self.on_refused = callback, max_bytes, on_refused
        self.received = self.oversize = self.malformed = self.largest_bytes = 0
        self.subscription = node.create_subscription(msg_type, topic, self._on_msg, qos)

    def _on_msg(self, msg):
        self.received += 1
        self.callback(msg)


m.BoundedInput = TypedInput
node_main.bound_middleware_memory = lambda: False
raise SystemExit(m.main())
"""



def number(text: str) -> int | float:
    """A /diagnostics value: counts are integers, latencies decimals (microseconds)."""
    try:
        return int(text)
    except ValueError:
        return float(text)

def vm_rss_mb(pid: int) -> float | None:
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


#: What each target runs and watches: the node (module and parameters; ``{bag}`` is the
#: recorder's output), the topic it publishes whose rate and values are checked, and the
#: name of its ``/diagnostics`` status. reference_node publishes on its own 50 Hz timer
#: besides its answers to odometry; agent_node publishes a command per pair and its
#: watchdog zero commands while no pair arrives, so its rate is that of the watchdog's
#: 50 Hz ticks (as sim_node's is its ticks); the recorder publishes nothing (its counts
#: come from its bag).
TARGETS = {
    'sim': {'module': 'omni_sim.sim_node', 'params': (), 'output': '/odom',
            'diag': 'sim_node'},
    'reference': {'module': 'omni_sim.reference_node', 'params': ('rate_hz:=50.0',),
                  'output': '/reference', 'diag': 'reference_node'},
    'agent': {'module': 'omni_ddpg_agent.ros.agent_node', 'params': (), 'output': '/wheel_cmd',
              'diag': 'agent_node'},
    'recorder': {'module': 'omni_msgs_util.recorder_node',
                 'params': ('topics:=[/wheel_cmd,/initialpose]', 'output:={bag}'),
                 'output': None, 'diag': None},
}
#: The flood publisher's topic names (as it publishes them) -> the target's input names.
INPUTS = {'odom': 'odom', '/reference_node/path': 'path', 'reference': 'reference',
          'wheel_cmd': 'wheel_cmd', 'initialpose': 'initialpose'}


def finite_values(topic: str, data: bytes) -> bool:
    """Whether a message the target published holds only finite numbers."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    if topic == '/odom':
        msg = deserialize_message(data, Odometry)
        p, t = msg.pose.pose, msg.twist.twist
        values = [p.position.x, p.position.y, p.orientation.z, p.orientation.w,
                  t.linear.x, t.linear.y, t.angular.z]
    elif topic == '/reference':
        msg = deserialize_message(data, MultiDOFJointTrajectory)
        values = []
        for pt in msg.points:
            for tf in pt.transforms:
                values += [tf.translation.x, tf.translation.y, tf.rotation.z, tf.rotation.w]
            for tw in list(pt.velocities) + list(pt.accelerations):
                values += [tw.linear.x, tw.linear.y, tw.angular.z]
    else:
        values = list(deserialize_message(data, Float64MultiArray).data)
    return all(math.isfinite(v) for v in values)


def run(seconds: float, mix: str = 'full', seed: int = 1, warmup: float = 10.0,
        node_params: tuple[str, ...] = (), baseline: str | None = None,
        env: dict[str, str] | None = None, flood_args: tuple[str, ...] = (),
        target: str = 'sim') -> dict:
    """One flood against a fresh node of ``target`` (`TARGETS`); the figures as a dict
    (see the module doc)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from omni_msgs_util import bag, topics

    spec = TARGETS[target]
    if baseline is not None and target != 'sim':
        raise ValueError('--baseline typed is the sim node as it was; only with --target sim')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randrange(100, 200)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    flood_env = dict(os.environ)
    node_env = {**os.environ, **(env or {})}  # env: for the node only
    logs = tempfile.TemporaryDirectory()
    bag_path = Path(logs.name) / 'flood.mcap'
    if target == 'recorder':  # the bag holds what the recorder takes: about 40 MB/s
        need, free = RECORDER_BYTES_PER_S * seconds, shutil.disk_usage(logs.name).free
        if free < need:
            logs.cleanup()
            raise RuntimeError(f'the recorder flood of {seconds:.0f} s writes about '
                               f'{need / 1e9:.1f} GB; {logs.name} has {free / 1e9:.1f} GB free')
    params = [p.format(bag=bag_path) for p in spec['params']] + list(node_params)
    ros_args = ['--ros-args'] + [a for p in params for a in ('-p', p)]
    node_cmd = ([sys.executable, '-c', TYPED_BASELINE] if baseline == 'typed'
                else [sys.executable, '-m', spec['module']])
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
    out_topic = spec['output']
    output = {'received': 0, 'nonfinite': 0, 'times': []}
    diags: list[tuple[float, dict[str, int]]] = []

    def on_output(data: bytes) -> None:
        output['received'] += 1
        output['times'].append(time.monotonic())
        if not finite_values(out_topic, data):
            output['nonfinite'] += 1

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if spec['diag'] and s.name.startswith(spec['diag']):
                diags.append((time.monotonic(), {kv.key: number(kv.value) for kv in s.values}))

    if out_topic is not None:
        types = {'/odom': 'nav_msgs.msg:Odometry', '/reference':
                 'trajectory_msgs.msg:MultiDOFJointTrajectory',
                 '/wheel_cmd': 'std_msgs.msg:Float64MultiArray'}
        module, cls = types[out_topic].split(':')
        mon.create_subscription(getattr(__import__(module, fromlist=[cls]), cls), out_topic,
                                on_output, topics.reliable(100), raw=True)
    mon.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, topics.reliable(100))

    def started() -> bool:
        if out_topic is None:  # the recorder: subscribed (to /initialpose once published)
            return mon.count_subscribers('/wheel_cmd') > 0
        if target == 'agent':  # with no inputs yet it sends one zero, then nothing (which
            # the monitor may miss): its once-a-second /diagnostics say it is up
            return bool(diags)
        return output['received'] > 0

    rss: list[tuple[float, float]] = []
    flood = None
    try:
        end = time.monotonic() + 60.0
        while not started() and time.monotonic() < end and node.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        if not started():
            raise RuntimeError(f'{target} did not start: {tail(node_log)}')
        t_quiet = time.monotonic() + 2.0
        while time.monotonic() < t_quiet:
            executor.spin_once(timeout_sec=0.05)
        rss_start = vm_rss_mb(node.pid)
        diag_base = diags[-1][1] if diags else {}
        flood = subprocess.Popen([sys.executable, str(HERE / 'flood_publisher.py'),
                                  '--target', target, '--seconds', str(seconds), '--mix', mix,
                                  '--seed', str(seed), *flood_args],
                                 env=flood_env, stdout=subprocess.PIPE, stderr=flood_log,
                                 text=True)
        t0 = None  # the flood's start: the diagnostics before the first one that counts it
        next_sample = time.monotonic()
        while flood.poll() is None:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if t0 is None and len(diags) > 1 and sum(
                    v - diag_base.get(k, 0) for k, v in diags[-1][1].items()
                    if k.endswith('received')) > 0:
                t0 = diags[-2][0]
            if now >= next_sample:
                rss.append((now, vm_rss_mb(node.pid) or 0.0))
                next_sample += 0.5
            if node.poll() is not None:
                raise RuntimeError(f'{target} died: {tail(node_log)}')
        t_end = time.monotonic()
        drain = t_end + 2.5  # the diagnostics after the flood (1 Hz)
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.05)
        rss_after = vm_rss_mb(node.pid)
        final = diags[-1][1] if diags else {}  # the flood's counts, before the probe below
        after_flood = command_after_flood(mon, executor, diags, final) if target == 'sim' \
            else None
        out = flood.stdout.read().strip().splitlines()
        if flood.returncode != 0 or not out:
            raise RuntimeError(f'the flood failed: {tail(flood_log)}')
        report = json.loads(out[-1])
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
        node.send_signal(signal.SIGINT)
        try:
            node.wait(30)
        except subprocess.TimeoutExpired:
            node.kill()
        executor.shutdown()
        mon.destroy_node()
        rclpy.try_shutdown(context=context)
        node_log.close()
        flood_log.close()
        recorded = {}
        if target == 'recorder' and node.returncode == 0:
            summary = bag.bag_summary(bag_path)
            recorded = {t['name']: t['count'] for t in summary['topics']}
            recorded['bag_bytes'] = summary['size_bytes']
        logs.cleanup()
    t0 = t0 if t0 is not None else t_end - report['wall_s'] - 1.0

    def delta(key: str) -> int:
        return final.get(key, 0) - diag_base.get(key, 0)

    window = (t0 + 1.0, t_end)  # the flood, less a second for it to reach the node
    in_window = [t for t in output['times'] if window[0] <= t <= window[1]]
    out_rate_hz = len(in_window) / (window[1] - window[0]) if out_topic else None
    rate_hz = out_rate_hz
    ticks = {'sim': 'ticks', 'agent': 'watchdog_ticks'}.get(target)
    if ticks:
        # the tick count follows wall time (a reset takes the next tick); a stalled timer
        # drops its backlog past 10 periods, so ticks fall behind
        in_flood = [(t, c) for t, c in diags if t0 <= t <= t_end]
        first, last = in_flood[0], in_flood[-1]
        rate_hz = (last[1][ticks] - first[1][ticks]) / (last[0] - first[0])
    after_warm = [(t, r) for t, r in rss if t >= t0 + warmup]
    warm_rss = after_warm[0][1] if after_warm else None
    growth = max(r for _, r in after_warm) - warm_rss if after_warm else None
    gaps = [b - a for a, b in zip(output['times'], output['times'][1:]) if a >= t0]
    counted = count(target, report, delta, recorded)
    result = {
        'target': target, 'mix': mix, 'seed': seed, 'seconds': seconds, 'warmup_s': warmup,
        'baseline': baseline or 'bounded', 'node_params': params,
        'flood_args': list(flood_args),
        'env': {k: v for k, v in (env or {}).items() if k.startswith(('FAST', 'RMW', 'MALLOC'))},
        'flood': report,
        'rss_mb': {'before_flood': rss_start, 'after_warmup': warm_rss,
                   'max': max(r for _, r in rss) if rss else None,
                   'end_of_flood': rss[-1][1] if rss else None, 'after': rss_after,
                   'growth_after_warmup': growth, 'bound': RSS_GROWTH_MAX_MB,
                   'samples': [(round(t - t0, 1), round(r, 1)) for t, r in rss]},
        'rate_hz': rate_hz,
        'output': None if out_topic is None else {
            'topic': out_topic, 'received': output['received'], 'rate_hz': out_rate_hz,
            'nonfinite': output['nonfinite'], 'max_gap_s': max(gaps) if gaps else None},
        'counted': counted,
        'node_exit': node.returncode,
    }
    result['met'] = bool(
        growth is not None and growth <= RSS_GROWTH_MAX_MB and node.returncode == 0
        and (out_topic is None or (min(rate_hz, out_rate_hz if target != 'agent' else
                                       rate_hz) >= RATE_MIN_FRACTION * 50.0
                                   and output['nonfinite'] == 0)))
    if target == 'sim':
        result['odom'] = result['output']  # the name earlier results use
        result['after_flood'] = after_flood
    return result


def command_after_flood(mon, executor, diags: list, before: dict,
                        limit_s: float = 10.0) -> dict:
    """Whether sim_node takes a valid ``/wheel_cmd`` once the flood is over: one every
    0.1 s until its diagnostics count one more accepted command than ``before`` (or
    ``limit_s``). During the flood its depth-1 command queue may let none through (on a
    slow machine the large messages' fragments fill it); a reader that stayed stuck would
    take none after it either."""
    from std_msgs.msg import Float64MultiArray

    from omni_msgs_util import topics

    pub = mon.create_publisher(Float64MultiArray, 'wheel_cmd', topics.COMMAND)
    t_start = time.monotonic()
    sent, next_send = 0, t_start
    latest = before
    while time.monotonic() < t_start + limit_s:
        if time.monotonic() >= next_send:
            pub.publish(Float64MultiArray(data=[0.5, -0.5, 0.25]))
            sent += 1
            next_send += 0.1
        executor.spin_once(timeout_sec=0.02)
        latest = diags[-1][1] if diags else {}
        if latest.get('accepted', 0) > before.get('accepted', 0):
            break
    mon.destroy_publisher(pub)
    return {'commands_sent': sent, 'seconds': round(time.monotonic() - t_start, 2),
            **{k: latest.get(k, 0) - before.get(k, 0)
               for k in ('wheel_cmd_received', 'accepted')}}


def count(target: str, report: dict, delta, recorded: dict) -> dict:
    """What the flood sent on each input against what the node counted: received, refused
    for a reason, accepted, and dropped by the keep-last queue (sent - received)."""
    sent = {INPUTS[t]: v['messages'] for t, v in report['per_topic'].items()}
    if target == 'sim':
        cmd_sent, pose_sent = sent.get('wheel_cmd', 0), sent.get('initialpose', 0)
        return {
            'wheel_cmd': {'sent': cmd_sent, 'received': delta('wheel_cmd_received'),
                          'accepted': delta('accepted'), 'clipped': delta('clipped'),
                          **{f'rejected_{r}': delta(f'rejected_{r}')
                             for r in ('wrong_length', 'non_finite', 'oversize', 'malformed')},
                          'dropped_by_queue': cmd_sent - delta('wheel_cmd_received')},
            'initialpose': {'sent': pose_sent, 'received': delta('initialpose_received'),
                            **{k: delta(f'initialpose_{k}')
                               for k in ('accepted', 'non_finite', 'wrong_frame', 'oversize',
                                         'malformed')},
                            'dropped_by_queue': pose_sent - delta('initialpose_received')},
            'reset': {'calls': report['service_calls'], 'served': delta('resets'),
                      'replies_received': report['service_replies']},
        }
    if target == 'recorder':
        return {name: {'sent': n, 'recorded': recorded.get(f'/{name}', 0),
                       'dropped_by_queue': n - recorded.get(f'/{name}', 0)}
                for name, n in sent.items()} | {'bag_bytes': recorded.get('bag_bytes', 0)}
    counted = {name: {'sent': n, **{k: delta(f'{name}_{k}')
                                    for k in ('received', 'oversize', 'malformed')},
                      'dropped_by_queue': n - delta(f'{name}_received')}
               for name, n in sent.items()}
    extras = {'reference': ('published', 'corrections', 'paths_accepted', 'paths_rejected'),
              'agent': ('commands', 'nonfinite_commands', 'stale_zeros', 'bad_odometry',
                        'bad_references', 'wrong_episode', 'watchdog_ticks')}
    counted['node'] = {k: delta(k) for k in extras[target]}
    if target == 'reference':
        counted['reset'] = {'calls': report['service_calls'],
                            'replies_received': report['service_replies']}
    return counted


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='20 s, results in *.quick.json')
    ap.add_argument('--seconds', type=float, default=None, help='60 (20 with --quick)')
    ap.add_argument('--warmup', type=float, default=10.0)
    ap.add_argument('--target', choices=tuple(TARGETS), default='sim')
    ap.add_argument('--mix', choices=('full', 'small', 'large'), default='full')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--param', action='append', default=[], help='NAME:=VALUE for the node')
    ap.add_argument('--env', action='append', default=[], help='NAME=VALUE for the node')
    ap.add_argument('--baseline', choices=('typed',), default=None)
    ap.add_argument('--flood-arg', action='append', default=[],
                    help='passed to flood_publisher.py (e.g. --flood-arg=--depth=1000)')
    ap.add_argument('--label', default=None, help='results in flood.LABEL.json')
    args = ap.parse_args()
    seconds = args.seconds or (20.0 if args.quick else 60.0)
    env = dict(e.split('=', 1) for e in args.env)
    result = run(seconds, args.mix, args.seed, min(args.warmup, seconds / 2),
                 tuple(args.param), args.baseline, env, tuple(args.flood_arg), args.target)
    label = args.label or (None if args.target == 'sim' else args.target)
    write('flood' + (f'.{label}' if label else ''), {
        'description': f'{args.target} node under a flood of hostile input: memory, rate, '
                       'counts',
        'versions': versions('ros-jazzy-rclpy'), **result}, args.quick)


if __name__ == '__main__':
    main()
