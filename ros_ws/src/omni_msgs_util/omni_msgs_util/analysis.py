"""omni-bag: inspect, analyse and export the system's bags (ROS-free: CDR is decoded with
the schemas stored in the bag, or else the installed ``.msg`` files, by mcap_ros2's
pure-Python decoder).

    omni-bag info BAG [--namespace NS]
    omni-bag analyze BAG [--json] [--out DIR] [--settle 5] [--namespace NS]
    omni-bag export BAG --csv DIR [--namespace NS]
    omni-bag recover BAG OUT.mcap

BAG is our MCAP file or folder, or a bag ``ros2 bag record`` wrote (a folder with
``metadata.yaml`` and one or several MCAP or sqlite3 files, see `bag_dir`); with
``--namespace /robot1`` the topics under ``/robot1`` are read as the system's topics.

``analyze`` pairs ``/odom`` with ``/reference`` by equal stamps (the reference node
stamps each reference with the odometry it answers) within the last episode of the bag
(``/episode_start``), and reports RMSE after ``--settle`` s, maximum and final error,
heading error, wheel-command statistics and the simulator's clipped and rejected
command counts (from ``/diagnostics``); PNGs of the path against the reference, the error
against time and the wheel commands go to ``--out``.

A bag that is cut short or damaged makes ``info``, ``analyze`` and ``export`` stop with
exit status 2 and a message naming the file and the damage (its summary and its chunks
are checked by their CRCs); ``recover`` writes every message of each intact chunk into a
complete bag and prints what it saved and which chunks it skipped, and why.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import struct
import sys
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from .bag import BagError, recover
from .bag_dir import RecordedBag

NS = 1_000_000_000

#: What mcap_ros2's decoder raises on CDR bytes that do not fit the definition: a read
#: past the end (struct.error), a string that is not UTF-8 (UnicodeDecodeError, a
#: ValueError) or an offset outside the data (RuntimeError, from its CdrReader.seek).
CDR_ERRORS = (struct.error, ValueError, IndexError, RuntimeError)
try:  # the rosidl parser that mcap_ros2 vendors raises exceptions of its own
    from mcap_ros2._vendor.rosidl_adapter.parser import InvalidSpecification, InvalidValue
    _PARSER_ERRORS: tuple[type[Exception], ...] = (InvalidSpecification, InvalidValue)
except ImportError:
    _PARSER_ERRORS = ()
#: ...and on a definition text that does not parse: that parser's errors, and
#: ValueError / KeyError / NotImplementedError from building the decoder.
SCHEMA_ERRORS = (*_PARSER_ERRORS, McapError, ValueError, KeyError, NotImplementedError)


class Decoder:
    """Decodes CDR bytes with the bag's own schemas (or the installed definitions)."""

    def __init__(self, recorded: RecordedBag) -> None:
        self._bag = recorded
        self._factory = DecoderFactory()
        self._cache: dict[str, Any] = {}

    def known(self, type_name: str) -> bool:
        return type_name in self._cache or self._bag.schema(type_name) is not None

    def __call__(self, type_name: str, data: bytes) -> Any:
        if type_name not in self._cache:
            found = self._bag.schema(type_name)
            if found is None:
                raise BagError(f'no definition of {type_name}, in the bag or installed')
            schema = Schema(id=len(self._cache) + 1, name=type_name, encoding=found[0],
                            data=found[1].encode())  # the factory caches by id
            try:
                decoder = self._factory.decoder_for('cdr', schema)
            except SCHEMA_ERRORS as err:
                raise BagError(f'{self._bag.path}: the definition of {type_name} does not '
                               f'parse ({type(err).__name__}: {err})') from None
            if decoder is None:
                raise BagError(f'{self._bag.path}: {type_name} is defined as '
                               f'{found[0]!r}, not ros2msg')
            self._cache[type_name] = decoder
        try:
            return self._cache[type_name](data)
        except CDR_ERRORS as err:
            raise BagError(f'{self._bag.path}: a {type_name} message does not decode '
                           f'({type(err).__name__}: {err})') from None


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * NS + int(header.stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def load_run(path: str | Path, namespace: str = '') -> dict[str, Any]:
    """The arrays of a run: odometry, references, wheel commands, episode starts,
    diagnostics, by stamp (ns)."""
    with RecordedBag(path, namespace) as recorded:
        return _load_run(recorded)


def _load_run(recorded: RecordedBag) -> dict[str, Any]:
    summary = recorded.summary()
    decode = Decoder(recorded)
    odom: dict[int, list[float]] = {}
    refs: dict[int, tuple[int, list[float]]] = {}
    cmds: list[tuple[int, list[float]]] = []
    episodes: list[int] = []
    diag: dict[str, str] = {}
    for m in recorded.messages(['/odom', '/reference', '/wheel_cmd', '/episode_start',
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


def analyze(path: str | Path, settle: float = 5.0, until: float | None = None,
            namespace: str = '') -> dict[str, Any]:
    from .metrics import tracking_metrics
    run = load_run(path, namespace)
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


def export_csv(path: str | Path, out: Path, namespace: str = '') -> list[Path]:
    """One CSV per topic: log and publish time (ns), then every field, flattened. Topics
    of a type with no definition (in the bag or installed) are skipped with a note."""
    with RecordedBag(path, namespace) as recorded:
        return _export_csv(recorded, out)


def _export_csv(recorded: RecordedBag, out: Path) -> list[Path]:
    decode = Decoder(recorded)
    skipped = {t['name']: t['type'] for t in recorded.summary()['topics']
               if not decode.known(t['type'])}
    for name, type_name in skipped.items():
        print(f'omni-bag: note: {name} skipped, no definition of {type_name}',
              file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    writers: dict[str, tuple[Any, Any, list[str]]] = {}
    try:
        for m in recorded.messages(t for t in recorded.topics if t not in skipped):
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
    lines = [f"Files:             {', '.join(s.get('files') or [s['file']])}",
             f"Bag size:          {s['size_bytes'] / 1024:.1f} KiB",
             f"Storage id:        {s.get('storage', 'mcap')}",
             f"Duration:          {s['duration_s']:.3f}s",
             f"Start:             {s['start_ns'] / NS:.9f}",
             f"End:               {s['end_ns'] / NS:.9f}",
             f"Messages:          {s['messages']}",
             *([f"Chunks:            {s['chunks']}"] if s.get('chunks') is not None else []),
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
    for name in ('info', 'analyze', 'export'):
        sub.choices[name].add_argument(
            '--namespace', default='', help='read the topics under this namespace, e.g. /robot1')
    p = sub.add_parser('recover', help='save the intact chunks of a cut or damaged bag')
    p.add_argument('bag', type=Path)
    p.add_argument('output', type=Path)
    args = ap.parse_args(argv)
    try:
        if args.cmd == 'info':
            with RecordedBag(args.bag, args.namespace) as recorded:
                s = recorded.summary()
            print(json.dumps(s, indent=2) if args.json else format_info(s))
        elif args.cmd == 'analyze':
            result = analyze(args.bag, args.settle, args.until, args.namespace)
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
            for f in export_csv(args.bag, args.csv, args.namespace):
                print(f)
        else:
            print(recover(args.bag, args.output).report())
    except BagError as err:
        print(f'omni-bag: error: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
