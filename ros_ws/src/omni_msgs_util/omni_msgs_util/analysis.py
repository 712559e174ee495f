"""omni-bag: inspect, analyse and export the system's bags (ROS-free: CDR is decoded with
the schemas stored in the bag, by mcap_ros2's pure-Python decoder).

    omni-bag info BAG
    omni-bag analyze BAG [--json] [--out DIR] [--settle 5]
    omni-bag export BAG --csv DIR
    omni-bag recover BAG OUT.mcap

``analyze`` pairs ``/odom`` with ``/reference`` by equal stamps (the reference node
stamps each reference with the odometry it answers) within the last episode of the bag
(``/episode_start``), and reports RMSE after ``--settle`` s, maximum and final error,
heading error, wheel-command statistics and the simulator's clipped and rejected
command counts (from ``/diagnostics``); PNGs of the path against the reference, the error
against time and the wheel commands go to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from .bag import BagError, bag_summary, read_messages, recover

NS = 1_000_000_000


class Decoder:
    """Decodes CDR bytes with the bag's own schemas."""

    def __init__(self, path: Path) -> None:
        from mcap.reader import make_reader
        with open(path, 'rb') as fh:
            summary = make_reader(fh).get_summary()
        self._schemas = {s.name: s for s in (summary.schemas.values() if summary else [])}
        self._factory = DecoderFactory()
        self._cache: dict[str, Any] = {}

    def __call__(self, type_name: str, data: bytes) -> Any:
        if type_name not in self._cache:
            schema: Schema | None = self._schemas.get(type_name)
            if schema is None:
                raise BagError(f'no schema for {type_name} in the bag')
            self._cache[type_name] = self._factory.decoder_for('cdr', schema)
        return self._cache[type_name](data)


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * NS + int(header.stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def load_run(path: str | Path) -> dict[str, Any]:
    """The arrays of a run: odometry, references, wheel commands, episode starts,
    diagnostics, by stamp (ns)."""
    from .bag import bag_file
    f = bag_file(path)
    summary = bag_summary(f)
    decode = Decoder(f)
    odom: dict[int, list[float]] = {}
    refs: dict[int, tuple[int, list[float]]] = {}
    cmds: list[tuple[int, list[float]]] = []
    episodes: list[int] = []
    diag: dict[str, str] = {}
    for m in read_messages(f, ['/odom', '/reference', '/wheel_cmd', '/episode_start',
                               '/diagnostics']):
        msg = decode(m.type, m.data)
        if m.topic == '/odom':
            p, t = msg.pose.pose, msg.twist.twist
            odom[_stamp(msg.header)] = [p.position.x, p.position.y, _yaw(p.orientation),
                                        t.linear.x, t.linear.y, t.angular.z]
        elif m.topic == '/reference':
            if msg.points and msg.points[0].transforms:
                pt = msg.points[0]
                tf = pt.transforms[0]
                tfs = int(pt.time_from_start.sec) * NS + int(pt.time_from_start.nanosec)
                # a later reference of the same stamp (a correction) replaces the earlier
                refs[_stamp(msg.header)] = (tfs, [tf.translation.x, tf.translation.y,
                                                  _yaw(tf.rotation)])
        elif m.topic == '/wheel_cmd':
            cmds.append((m.log_time_ns, list(msg.data)))
        elif m.topic == '/episode_start':
            episodes.append(int(msg.stamp.sec) * NS + int(msg.stamp.nanosec))
        elif m.topic == '/diagnostics':
            for st in msg.status:
                if st.hardware_id == 'omni_sim':
                    diag = {kv.key: kv.value for kv in st.values}
    return {'summary': summary, 'odom': odom, 'refs': refs, 'cmds': cmds,
            'episodes': sorted(set(episodes)), 'diagnostics': diag}


def analyze(path: str | Path, settle: float = 5.0,
            until: float | None = None) -> dict[str, Any]:
    from .metrics import tracking_metrics
    run = load_run(path)
    names = {t['name'] for t in run['summary']['topics']}
    for needed in ('/odom', '/reference'):
        if needed not in names or not (run['odom'] if needed == '/odom' else run['refs']):
            raise BagError(f'{path}: no {needed} messages; analyze needs /odom and /reference')
    if run['episodes']:  # the last episode; references of that episode only
        start = run['episodes'][-1]
        stamps = sorted(s for s in run['odom'] if s >= start and s in run['refs']
                        and s - run['refs'][s][0] == start)
    else:
        start = min(run['odom'])
        stamps = sorted(s for s in run['odom'] if s in run['refs'])
    if until is not None:
        stamps = [s for s in stamps if s - start <= until * NS]
    if not stamps:
        raise BagError(f'{path}: no odometry and reference share a stamp in the last episode')
    t = (np.array(stamps) - start) / NS
    pose = np.array([run['odom'][s][:3] for s in stamps])
    ref = np.array([run['refs'][s][1] for s in stamps])
    cmds = np.array([c for _, c in run['cmds'] if len(c) == 3]).reshape(-1, 3)
    metrics = tracking_metrics(t, pose, ref, None, settle=settle)
    out: dict[str, Any] = {'bag': run['summary']['file'], 'episode_start_ns': start,
                           'pairs': len(stamps), 'metrics': metrics,
                           'unpaired_odometry': len([s for s in run['odom'] if s >= start]) -
                           len(stamps)}
    if len(cmds):
        out['wheel_commands'] = {
            'count': len(run['cmds']), 'mean_rad_s': cmds.mean(axis=0).tolist(),
            'rms_rad_s': np.sqrt((cmds**2).mean(axis=0)).tolist(),
            'max_abs_rad_s': np.abs(cmds).max(axis=0).tolist()}
    if run['diagnostics']:
        out['simulator'] = {k: int(v) if v.lstrip('-').isdigit() else v
                            for k, v in run['diagnostics'].items()}
    out['_arrays'] = {'t': t, 'pose': pose, 'ref': ref,
                      'cmd_t': (np.array([c for c, v in run['cmds'] if len(v) == 3]) -
                                (run['cmds'][0][0] if run['cmds'] else 0)) / NS,
                      'cmd': cmds}
    return out


def plot(result: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    a = result['_arrays']
    out.mkdir(parents=True, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot(a['ref'][:, 0], a['ref'][:, 1], 'k--', lw=1, label='/reference')
    ax.plot(a['pose'][:, 0], a['pose'][:, 1], lw=1.5, label='/odom')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend()
    ax.set_title('path')
    files.append(out / 'path.png')
    fig.savefig(files[-1], dpi=110, bbox_inches='tight')
    plt.close(fig)
    err = np.hypot(*(a['ref'][:, :2] - a['pose'][:, :2]).T)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(a['t'], 100 * err)
    ax.set_xlabel('t since episode start [s]')
    ax.set_ylabel('position error [cm]')
    ax.set_title(f"RMSE after settling {100 * result['metrics']['rmse_m']:.2f} cm")
    files.append(out / 'error.png')
    fig.savefig(files[-1], dpi=110, bbox_inches='tight')
    plt.close(fig)
    if len(a['cmd']):
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for i in range(3):
            ax.plot(a['cmd_t'], a['cmd'][:, i], lw=0.8, label=f'wheel {i + 1}')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('/wheel_cmd [rad/s]')
        ax.legend()
        files.append(out / 'wheel_cmd.png')
        fig.savefig(files[-1], dpi=110, bbox_inches='tight')
        plt.close(fig)
    return files


def _flatten(obj: Any, prefix: str = '') -> dict[str, Any]:
    fields = getattr(obj, '__slots__', None) or list(getattr(obj, '__dict__', {}))
    if fields and not isinstance(obj, (str, bytes)):
        d = {f: getattr(obj, f) for f in fields}
        out: dict[str, Any] = {}
        for k, v in d.items():
            if k.startswith('_'):
                continue
            out.update(_flatten(v, f'{prefix}{k}.'))
        return out
    if isinstance(obj, (list, tuple)) or hasattr(obj, 'tolist'):
        items = list(obj)
        if items and not isinstance(items[0], (int, float, str, bool)):
            out = {}
            for i, v in enumerate(items):
                out.update(_flatten(v, f'{prefix}{i}.'))
            return out
        return {prefix.rstrip('.'): ' '.join(str(v) for v in items)}
    return {prefix.rstrip('.'): obj}


def export_csv(path: str | Path, out: Path) -> list[Path]:
    """One CSV per topic: log and publish time (ns), then every field, flattened."""
    from .bag import bag_file
    f = bag_file(path)
    decode = Decoder(f)
    out.mkdir(parents=True, exist_ok=True)
    writers: dict[str, tuple[Any, Any, list[str]]] = {}
    try:
        for m in read_messages(f):
            row = {'log_time_ns': m.log_time_ns, 'publish_time_ns': m.publish_time_ns,
                   **_flatten(decode(m.type, m.data))}
            if m.topic not in writers:
                fh = open(out / (m.topic.strip('/').replace('/', '__') + '.csv'), 'w',
                          newline='')
                cols = list(row)
                w = csv.DictWriter(fh, fieldnames=cols, extrasaction='ignore')
                w.writeheader()
                writers[m.topic] = (fh, w, cols)
            writers[m.topic][1].writerow(row)
    finally:
        for fh, _, _ in writers.values():
            fh.close()
    return sorted(out.glob('*.csv'))


def format_info(s: dict[str, Any]) -> str:
    lines = [f"Files:             {s['file']}",
             f"Bag size:          {s['size_bytes'] / 1024:.1f} KiB",
             'Storage id:        mcap',
             f"Duration:          {s['duration_s']:.3f}s",
             f"Start:             {s['start_ns'] / NS:.9f}",
             f"End:               {s['end_ns'] / NS:.9f}",
             f"Messages:          {s['messages']}",
             f"Chunks:            {s['chunks']}",
             'Topic information:']
    for t in s['topics']:
        lines.append(f"  Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
                     f"Serialization Format: {t['serialization_format']}")
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='omni-bag', description=__doc__.split('\n')[0])
    sub = ap.add_subparsers(dest='cmd', required=True)
    p = sub.add_parser('info', help='topics, types, counts, duration')
    p.add_argument('bag', type=Path)
    p.add_argument('--json', action='store_true')
    p = sub.add_parser('analyze', help='tracking metrics and plots')
    p.add_argument('bag', type=Path)
    p.add_argument('--json', action='store_true')
    p.add_argument('--out', type=Path, default=None, help='folder for the PNGs and JSON')
    p.add_argument('--settle', type=float, default=5.0)
    p.add_argument('--until', type=float, default=None,
                   help='only the first UNTIL s of the episode')
    p = sub.add_parser('export', help='CSV per topic')
    p.add_argument('bag', type=Path)
    p.add_argument('--csv', type=Path, required=True, help='output folder')
    p = sub.add_parser('recover', help='save the complete chunks of a truncated bag')
    p.add_argument('bag', type=Path)
    p.add_argument('output', type=Path)
    args = ap.parse_args(argv)
    try:
        if args.cmd == 'info':
            s = bag_summary(args.bag)
            print(json.dumps(s, indent=2) if args.json else format_info(s))
        elif args.cmd == 'analyze':
            result = analyze(args.bag, args.settle, args.until)
            public = {k: v for k, v in result.items() if not k.startswith('_')}
            if args.out:
                files = plot(result, args.out)
                (args.out / 'analysis.json').write_text(json.dumps(public, indent=2) + '\n')
                public['files'] = [str(f) for f in files] + [str(args.out / 'analysis.json')]
            if args.json:
                print(json.dumps(public, indent=2))
            else:
                m = public['metrics']
                print(f"{public['pairs']} odometry/reference pairs in the last episode: RMSE "
                      f"{100 * m['rmse_m']:.2f} cm (after {args.settle:g} s), max "
                      f"{100 * m['max_error_m']:.2f} cm, final {100 * m['final_error_m']:.2f} "
                      f"cm, heading RMSE {math.degrees(m['heading_rmse_rad']):.2f} deg")
                if 'simulator' in public:
                    sim = public['simulator']
                    print(f"simulator: {sim.get('accepted')} commands accepted, "
                          f"{sim.get('clipped')} clipped, {sim.get('rejected')} rejected")
        elif args.cmd == 'export':
            for f in export_csv(args.bag, args.csv):
                print(f)
        else:
            n = recover(args.bag, args.output)
            print(f'{n} messages saved to {args.output}')
    except BagError as err:
        print(f'omni-bag: error: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
