"""omni-bag: inspect, analyse, export and recover the system's bags.

ROS-free: CDR is decoded with the schemas stored in the bag, or else the installed ``.msg``
files, by mcap_ros2's pure-Python decoder.

    omni-bag info BAG [--namespace NS]
    omni-bag analyze BAG [--json] [--out DIR] [--settle 5] [--until S] [--bound 40]
                     [--namespace NS]
    omni-bag export BAG --csv DIR [--namespace NS]
    omni-bag recover BAG OUT.mcap

BAG is our MCAP file or folder, or a bag ``ros2 bag record`` wrote (a folder with
``metadata.yaml`` and one or several MCAP or sqlite3 files, see `bag_dir`); with
``--namespace /robot1`` the topics under ``/robot1`` are read as the system's topics.

``analyze`` pairs ``/odom`` with ``/reference`` by equal stamps (the reference node
stamps each reference with the odometry it answers) within the last episode of the bag
(``/episode_start``), and reports RMSE after ``--settle`` s (and, when the reference stops
before the end, over the time it moves), maximum and final error, heading error,
wheel-command statistics and the simulator's clipped and rejected command counts (from
``/diagnostics``: cumulative since sim_node started, not of the episode); PNGs of the path
against the reference (and the ``/reference_path`` waypoints), the error against time (log
scale) and the wheel commands (with their bound: the one the simulator's diagnostics state,
else ``--bound``, else 40 rad/s) go to ``--out``. Every time in the results and the plots is
simulated time since the episode's start (the messages' stamps); a ``/wheel_cmd`` has no
stamp and is placed at the stamp of the latest ``/odom`` logged at or before it, the
odometry it answers. A bag of the realistic plant (sim_node ``plant:=realistic|mujoco``)
holds ``/ground_truth/odom`` beside ``/odom``, which is then wheel odometry: the errors are
those of the ground truth at the same stamps (``scored_on``), never of an estimate, and
``odometry_error_rmse_m`` says how far ``/odom`` drifted from it.

A bag that is cut short or damaged makes ``info``, ``analyze`` and ``export`` stop with
exit status 2 and a message naming the file and the damage (its summary and its chunks
are checked by their CRCs); ``recover`` writes every message of each intact chunk into a
complete bag and prints what it saved and which chunks it skipped, and why. When stdout
is closed early (``omni-bag info BAG | head``) every subcommand stops without a word, with
exit status 141 (128 + SIGPIPE).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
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
from .cli_help import HelpFormatter
from .metrics import tracking_metrics, wrap_angle

NS = 1_000_000_000
#: the realistic plant's ground truth (omni_msgs_util.topics.GROUND_TRUTH, at the root).
GROUND_TRUTH = '/ground_truth/odom'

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


#: The x label of every plot against time: one time base for all of a bag's plots.
TIME_LABEL = 't since episode start [s] (simulated)'
#: The command bound drawn when the bag does not state one: sim_node's default
#: ``wheel_speed_max`` (`omni_sim.params.SimConfig`), rad/s.
DEFAULT_WHEEL_SPEED_MAX = 40.0
#: The error plot's floor, cm: a log axis cannot show an error of 0.
ERROR_FLOOR_CM = 1e-4
#: A reference pose that changes by less than this (m, rad) stands still.
STILL_TOL = 1e-9
#: sim_node's WARN text when it clips commands (``_judge``): the bound it enforces.
_CLIP_TEXT = re.compile(r'clipped to \+-([0-9][0-9.eE+-]*)')
#: KeyValue keys in the simulator's diagnostics that would state the bound outright.
_BOUND_KEYS = ('wheel_speed_max', 'command_bound', 'bound')


def _positive(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and value > 0.0 else None


def load_run(path: str | Path, namespace: str = '') -> dict[str, Any]:
    """The arrays of a run: odometry, references, wheel commands, episode starts,
    diagnostics, by stamp (ns).

    :returns: ``odom`` (stamp -> x, y, phi, vx, vy, omega), ``odom_log`` (stamp -> log
        time of its first copy, ns), ``refs`` (stamp -> (time_from_start ns, x, y, phi)),
        ``cmds`` ((log time ns, values) in log-time order), ``cmd_stamps`` (per command the
        header stamp of the latest /odom logged at or before it, ns, None before any),
        ``episodes``, ``diagnostics`` (the simulator's last key-values), ``diagnostics_ns``
        (their header stamp), ``command_bound`` (the bound the simulator stated, or None),
        ``reference_paths`` ((log time ns, (K, 2) x, y in m) per /reference_path).
    """
    with RecordedBag(path, namespace) as recorded:
        return _load_run(recorded)


def _load_run(recorded: RecordedBag) -> dict[str, Any]:
    summary = recorded.summary()
    decode = Decoder(recorded)
    odom: dict[int, list[float]] = {}
    odom_log: dict[int, int] = {}
    odom_times: list[tuple[int, int]] = []  # (log time, stamp) in log-time order
    refs: dict[int, tuple[int, list[float]]] = {}
    cmds: list[tuple[int, list[float]]] = []
    episodes: list[int] = []
    diag: dict[str, str] = {}
    diag_ns: int | None = None
    bound: float | None = None
    paths: list[tuple[int, np.ndarray]] = []
    truth: dict[int, list[float]] = {}
    for m in recorded.messages(['/odom', '/reference', '/wheel_cmd', '/episode_start',
                                '/diagnostics', '/reference_path', GROUND_TRUTH]):
        msg = decode(m.type, m.data)
        if m.topic == GROUND_TRUTH:
            p = msg.pose.pose
            truth[_stamp(msg.header)] = [p.position.x, p.position.y, _yaw(p.orientation)]
        elif m.topic == '/odom':
            p, t = msg.pose.pose, msg.twist.twist
            stamp = _stamp(msg.header)
            odom[stamp] = [p.position.x, p.position.y, _yaw(p.orientation),
                           t.linear.x, t.linear.y, t.angular.z]
            odom_log.setdefault(stamp, m.log_time_ns)
            odom_times.append((m.log_time_ns, stamp))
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
            for st in msg.status:  # the simulator of this namespace (`diagnostics.qualified`;
                # bags recorded before the namespace was in the hardware_id: 'omni_sim')
                if st.hardware_id in ('omni_sim' + recorded.namespace, 'omni_sim'):
                    diag = {kv.key: kv.value for kv in st.values}
                    diag_ns = _stamp(msg.header)
                    stated = [_positive(diag[k]) for k in _BOUND_KEYS if k in diag]
                    found = _CLIP_TEXT.search(st.message)
                    stated.append(_positive(found.group(1).rstrip('.')) if found else None)
                    bound = next((b for b in stated if b is not None), bound)
        elif m.topic == '/reference_path':
            xy = [[ps.pose.position.x, ps.pose.position.y] for ps in msg.poses]
            paths.append((m.log_time_ns, np.array(xy, dtype=float).reshape(-1, 2)))
    # each command answers the latest odometry logged at or before it (ties included)
    logs = np.array([lt for lt, _ in odom_times], dtype=np.int64)
    at = np.searchsorted(logs, np.array([lt for lt, _ in cmds], dtype=np.int64),
                         side='right') - 1
    cmd_stamps = [odom_times[i][1] if i >= 0 else None for i in at.tolist()]
    return {'summary': summary, 'odom': odom, 'odom_log': odom_log, 'refs': refs,
            'cmds': cmds, 'cmd_stamps': cmd_stamps, 'episodes': sorted(set(episodes)),
            'diagnostics': diag, 'diagnostics_ns': diag_ns, 'command_bound': bound,
            'reference_paths': paths, 'ground_truth': truth}


def motion_end(t: np.ndarray, ref: np.ndarray, tol: float = STILL_TOL) -> float | None:
    """When the reference stops for good: the first sample time (s) from which its pose
    stays at its final value to the end of the window, or None when it moves until the
    last sample or does not move at all.

    :param t: ``(K,)`` sample times, s. :param ref: ``(K, 3)`` reference x, y (m), phi (rad).
    :param tol: largest change that counts as standing still, m and rad.
    """
    d = np.abs(ref - ref[-1])
    d[:, 2] = np.abs(wrap_angle(ref[:, 2] - ref[-1, 2]))
    moved = np.flatnonzero((d > tol).any(axis=1))
    if not len(moved) or moved[-1] + 1 >= len(t) - 1:
        return None
    return float(t[moved[-1] + 1])


def command_bound(stated: float | None, bound: float | None = None) -> dict[str, Any]:
    """The command bound to draw: ``value`` (rad/s, or u in voltage mode) and its
    ``source``: the bound the simulator stated in the bag first (it is what it enforced),
    else ``bound``, else sim_node's default `DEFAULT_WHEEL_SPEED_MAX`."""
    if stated is not None:
        return {'value': stated, 'source': "/diagnostics: sim_node's command bound"}
    if bound is not None:
        return {'value': float(bound), 'source': 'bound argument'}
    return {'value': DEFAULT_WHEEL_SPEED_MAX, 'source': "default: sim_node's wheel_speed_max"}


def analyze(path: str | Path, settle: float = 5.0, until: float | None = None,
            namespace: str = '', bound: float | None = None) -> dict[str, Any]:
    """Tracking figures of a bag's last episode (the module docstring); times in the
    results are simulated seconds since that episode's start (the messages' stamps).

    :param settle: samples in the first ``settle`` s are left out of the RMSE, s.
    :param until: only the first ``until`` s of the episode, s (None: all of it).
    :param namespace: read the topics under this namespace.
    :param bound: the wheel-command bound to draw when the bag does not state one (the
        simulator's ``clipped to +-B`` diagnostics), rad/s; None: 40, sim_node's default.
    :returns: ``episodes`` (episode starts in the bag), ``window_s`` ([0, the last pair's
        time]), ``pairs`` (odometry/reference pairs of the window), ``metrics``
        (`tracking_metrics`, its ``rmse_m`` over every pair after ``settle``),
        ``motion_end_s`` (`motion_end`, or None), ``rmse_moving_m`` and
        ``rmse_moving_window_s``: the RMSE over [settle, motion_end] (m; the same as
        ``rmse_m`` over [settle, end] when the reference does not stop early; None when no
        sample is in the window), ``wheel_cmd_messages`` (the /wheel_cmd messages of the
        window: each placed at the stamp of the odometry it answers), ``wheel_commands``
        (statistics of the window's 3-wheel commands, and ``count_in_bag``),
        ``command_bound`` (`command_bound`), ``reference_path_poses``, ``simulator`` (the
        simulator's last diagnostics: counts since sim_node started, not of the window)
        and ``simulator_t_s`` (their stamp), and the ``_arrays`` the plots draw (``t``,
        ``pose``, ``ref``, ``cmd_t``, ``cmd``, ``waypoints``).
    """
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
    truth = run['ground_truth']
    scored_on, odom_error = '/odom', None
    if truth:
        missing = [s for s in stamps if s not in truth]
        if missing:
            raise BagError(f'{path}: {len(missing)} of the {len(stamps)} odometry stamps have '
                           f'no {GROUND_TRUTH} (first at {(missing[0] - start) / NS:.3f} s); '
                           'a bag of the realistic plant must hold both')
        odom_pose, pose = pose, np.array([truth[s] for s in stamps])
        scored_on = GROUND_TRUTH
        odom_error = float(np.sqrt(np.mean(np.sum((odom_pose[:, :2] - pose[:, :2]) ** 2,
                                                  axis=1))))
    ref = np.array([run['refs'][s][1] for s in stamps])
    # the commands of the window, at the stamps of the odometry they answer
    window = [(s, c) for (_, c), s in zip(run['cmds'], run['cmd_stamps'])
              if s is not None and start <= s <= stamps[-1]]
    three = [(s, c) for s, c in window if len(c) == 3]
    cmds = np.array([c for _, c in three], dtype=float).reshape(-1, 3)
    cmd_t = (np.array([s for s, _ in three], dtype=np.int64) - start) / NS
    metrics = tracking_metrics(t, pose, ref, None, settle=settle)
    end_s = motion_end(t, ref)
    after = t >= t[0] + settle
    if not after.any():
        after = np.ones_like(t, dtype=bool)
    if end_s is None:
        moving_rmse: float | None = metrics['rmse_m']
        moving_window: list[float] | None = [float(t[after][0]), float(t[-1])]
    else:
        moving = after & (t <= end_s)
        err = np.hypot(ref[:, 0] - pose[:, 0], ref[:, 1] - pose[:, 1])
        moving_rmse = float(np.sqrt(np.mean(err[moving] ** 2))) if moving.any() else None
        moving_window = [float(t[after][0]), end_s] if moving.any() else None
    out: dict[str, Any] = {'bag': run['summary']['file'], 'episode_start_ns': start,
                           'episodes': len(run['episodes']), 'window_s': [0.0, float(t[-1])],
                           'pairs': len(stamps), 'wheel_cmd_messages': len(window),
                           'metrics': metrics, 'scored_on': scored_on,
                           'motion_end_s': end_s, 'rmse_moving_m': moving_rmse,
                           'rmse_moving_window_s': moving_window,
                           'unpaired_odometry': len([s for s in run['odom'] if s >= start]) -
                           len(stamps)}
    if len(cmds):
        out['wheel_commands'] = {
            'count': len(cmds), 'count_in_bag': len(run['cmds']),
            'mean_rad_s': cmds.mean(axis=0).tolist(),
            'rms_rad_s': np.sqrt((cmds**2).mean(axis=0)).tolist(),
            'max_abs_rad_s': np.abs(cmds).max(axis=0).tolist()}
    if odom_error is not None:
        out['odometry_error_rmse_m'] = odom_error
    out['command_bound'] = command_bound(run['command_bound'], bound)
    # the path the reference node published last before the window's end (else its first)
    paths = run['reference_paths']
    last_log = run['odom_log'][stamps[-1]]
    before = [xy for lt, xy in paths if lt <= last_log]
    waypoints = before[-1] if before else (paths[0][1] if paths else np.zeros((0, 2)))
    out['reference_path_poses'] = len(waypoints)
    if run['diagnostics']:
        out['simulator'] = {k: int(v) if v.lstrip('-').isdigit() else v
                            for k, v in run['diagnostics'].items()}
        out['simulator_t_s'] = (run['diagnostics_ns'] - start) / NS
    out['_arrays'] = {'t': t, 'pose': pose, 'ref': ref, 'cmd_t': cmd_t, 'cmd': cmds,
                      'waypoints': waypoints, 'label': scored_on}
    return out


def _time_axis(ax: Any, t_end: float) -> None:
    """The shared time axis: simulated seconds from the episode's start to the window's end."""
    ax.set_xlim(0.0, t_end if t_end > 0.0 else 1.0)
    ax.set_xlabel(TIME_LABEL)


def figures(result: dict[str, Any]) -> dict[str, Any]:
    """The plots of an `analyze` result as matplotlib Figures, by file name (``path.png``,
    ``error.png`` and, with commands in the window, ``wheel_cmd.png``), unsaved: their
    lines carry gids (``error``, ``settle``, ``motion_end``, ``wheel``, ``bound``,
    ``waypoints``, ``start``) for whoever checks what they show."""
    from matplotlib.figure import Figure
    a = result['_arrays']
    t_end = float(a['t'][-1])
    settle_end = (result.get('rmse_moving_window_s') or [None])[0]
    figs: dict[str, Any] = {}

    fig = Figure(figsize=(5.5, 5))
    ax = fig.subplots()
    # the robot under the reference: both stay visible where they coincide
    ax.plot(a['pose'][:, 0], a['pose'][:, 1], color='C0', lw=2.0, zorder=2,
            label=a.get('label', '/odom'))
    ax.plot(a['ref'][:, 0], a['ref'][:, 1], 'k--', lw=1.2, zorder=3, label='/reference')
    wp = np.asarray(a.get('waypoints', np.zeros((0, 2)))).reshape(-1, 2)
    if len(wp):
        ax.plot(wp[:, 0], wp[:, 1], ls='none', marker='o', ms=4, mfc='none', mec='C3',
                zorder=4, gid='waypoints', label='/reference_path')
    ax.plot(a['pose'][:1, 0], a['pose'][:1, 1], ls='none', marker='s', ms=7, color='C2',
            zorder=5, gid='start', label=f"start ({a.get('label', '/odom')})")
    ax.plot(a['ref'][:1, 0], a['ref'][:1, 1], ls='none', marker='x', ms=7, color='k',
            zorder=5, gid='reference_start', label='start (/reference)')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend(fontsize='small')
    ax.set_title('path')
    figs['path.png'] = fig

    err = np.hypot(*(a['ref'][:, :2] - a['pose'][:, :2]).T)
    fig = Figure(figsize=(7, 3.5))
    ax = fig.subplots()
    if settle_end is None:
        settle_end = float(a['t'][0])
    ax.axvspan(0.0, settle_end, color='0.88', zorder=0, gid='settle',
               label=f'settling, to t = {settle_end:g} s (not in the RMSE)')
    ax.plot(a['t'], np.maximum(100 * err, ERROR_FLOOR_CM), lw=1.0, gid='error',
            label='position error')
    end_s = result.get('motion_end_s')
    if end_s is not None:
        ax.axvline(end_s, color='k', ls=':', lw=1.0, gid='motion_end',
                   label=f'reference stops, t = {end_s:.2f} s')
    ax.set_yscale('log')
    _time_axis(ax, t_end)
    ax.set_ylabel(f'position error [cm] (floor {ERROR_FLOOR_CM:g})')
    window = result.get('rmse_moving_window_s')
    rmse = result.get('rmse_moving_m')
    if rmse is not None and window is not None:
        why = 'after settling, while the reference moves' if end_s is not None \
            else 'after settling'
        ax.set_title(f'RMSE {100 * rmse:.2f} cm over t = {window[0]:g} to {window[1]:.2f} s '
                     f'({why})', fontsize='medium')
    else:
        ax.set_title(f"RMSE {100 * result['metrics']['rmse_m']:.2f} cm after settling "
                     f'(to t = {t_end:.2f} s, the standstill included)', fontsize='medium')
    ax.legend(fontsize='small')
    figs['error.png'] = fig

    if len(a['cmd']):
        cmd = np.asarray(a['cmd'])
        b = result.get('command_bound') or command_bound(None)
        fig = Figure(figsize=(7, 3.5))
        ax = fig.subplots()
        for i in range(cmd.shape[1]):
            ax.plot(a['cmd_t'], cmd[:, i], lw=0.8, gid='wheel', label=f'wheel {i + 1}')
        ax.axhline(b['value'], color='r', ls='--', lw=0.8, gid='bound',
                   label=f"bound +-{b['value']:g} ({b['source'].split(':')[0]})")
        ax.axhline(-b['value'], color='r', ls='--', lw=0.8, gid='bound', label='_bound')
        _time_axis(ax, t_end)
        ax.set_ylabel('/wheel_cmd [rad/s]')
        ax.set_title(f"/wheel_cmd: {len(cmd)} commands, RMS {np.sqrt(np.mean(cmd ** 2)):.2f} "
                     f"rad/s (bound +-{b['value']:g} rad/s)", fontsize='medium')
        ax.legend(fontsize='small', ncol=4)
        figs['wheel_cmd.png'] = fig
    return figs


def plot(result: dict[str, Any], out: Path) -> list[Path]:
    """Save `figures` of an `analyze` result in ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, fig in figures(result).items():
        files.append(out / name)
        fig.savefig(files[-1], dpi=110, bbox_inches='tight')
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


#: The exit status when stdout is closed before omni-bag has written everything (``omni-bag
#: info BAG | head``): 128 + SIGPIPE, what a shell reports for a program that SIGPIPE
#: stops, so that ``set -o pipefail`` sees the cut as other tools' cuts.
EXIT_BROKEN_PIPE = 141


def _quiet_stdout() -> None:
    """Point stdout at devnull, so that the interpreter's last flush of what is still
    buffered does not fail again (Python's docs, "Note on SIGPIPE")."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # no file descriptor behind stdout (a StringIO)
        pass


def main(argv: list[str] | None = None) -> int:
    """omni-bag: exit status 0, 2 for a bag it cannot read, `EXIT_BROKEN_PIPE` (141) without
    a word when stdout is closed early (a reader such as ``head`` that has seen enough)."""
    try:
        status = _main(argv)
        sys.stdout.flush()  # here, not at exit, where a closed pipe could not be caught
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    return status


def _print_analysis(public: dict[str, Any], settle: float, until: float | None) -> None:
    """What ``omni-bag analyze`` prints, each count with the window it is of."""
    m = public['metrics']
    print(f"{public['pairs']} odometry/reference pairs in the last episode: RMSE "
          f"{100 * m['rmse_m']:.2f} cm (after {settle:g} s), max "
          f"{100 * m['max_error_m']:.2f} cm, final {100 * m['final_error_m']:.2f} "
          f"cm, heading RMSE {math.degrees(m['heading_rmse_rad']):.2f} deg")
    if public.get('scored_on', '/odom') != '/odom':
        print(f"  scored on {public['scored_on']} (the ground truth); /odom is wheel odometry, "
              f"{100 * public['odometry_error_rmse_m']:.2f} cm RMS from it")
    lo, hi = public['window_s']
    where = 'the last episode' if public.get('episodes') else \
        'the bag (no /episode_start: from its first odometry)'
    cut = f', cut by --until {until:g}' if until is not None else ''
    print(f'  window: {where}, t = {lo:g} to {hi:.2f} s simulated since its start{cut}: '
          f"{public['pairs']} odometry/reference pairs, {public['wheel_cmd_messages']} "
          '/wheel_cmd messages')
    end_s, rmse, span = (public.get(k) for k in ('motion_end_s', 'rmse_moving_m',
                                                  'rmse_moving_window_s'))
    if end_s is not None:
        figure = f'RMSE {100 * rmse:.2f} cm over t = {span[0]:g} to {span[1]:.2f} s' \
            if rmse is not None else 'no sample after settling'
        print(f'  the reference stands still from t = {end_s:.2f} s: {figure} (while it '
              'moves)')
    if 'simulator' in public:
        sim = public['simulator']
        print(f"simulator: {sim.get('accepted')} commands accepted, {sim.get('clipped')} "
              f"clipped, {sim.get('rejected')} rejected (cumulative since sim_node started, "
              f"from its last /diagnostics at t = {public['simulator_t_s']:.2f} s: not the "
              'window above)')


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='omni-bag', description=__doc__.split('\n')[0],
                                 formatter_class=HelpFormatter)
    sub = ap.add_subparsers(dest='cmd', required=True, metavar='COMMAND')
    formatter = HelpFormatter
    p = sub.add_parser('info', help='topics, types, counts, duration', formatter_class=formatter)
    p.add_argument('bag', type=Path, help='an MCAP file or a bag folder')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p = sub.add_parser('analyze', help='tracking metrics and plots', formatter_class=formatter)
    p.add_argument('bag', type=Path, help='an MCAP file or a bag folder')
    p.add_argument('--json', action='store_true', help='print the analysis as JSON')
    p.add_argument('--out', type=Path, default=None, metavar='DIR',
                   help='write analysis.json and the plots (path.png, error.png, '
                        'wheel_cmd.png) into this folder')
    p.add_argument('--settle', type=float, default=5.0, help='s left out of the RMSE')
    p.add_argument('--until', type=float, default=None,
                   help='only the first UNTIL s of the episode (default: all of it)')
    p.add_argument('--bound', type=float, default=None,
                   help='the wheel-command bound to draw when the bag states none, rad/s '
                   f"(default: {DEFAULT_WHEEL_SPEED_MAX:g}, sim_node's wheel_speed_max)")
    p = sub.add_parser('export', help='a CSV file per topic', formatter_class=formatter)
    p.add_argument('bag', type=Path, help='an MCAP file or a bag folder')
    p.add_argument('--out', '--csv', dest='csv', type=Path, required=True, metavar='DIR',
                   help='the folder the CSV files go into (--csv: the same)')
    for name in ('info', 'analyze', 'export'):
        sub.choices[name].add_argument(
            '--namespace', default='', help='read the topics under this namespace, e.g. '
                                            '/robot1 (default: the root namespace)')
    p = sub.add_parser('recover', help='save the intact chunks of a cut or damaged bag')
    p.add_argument('bag', type=Path, help='the damaged MCAP file')
    p.add_argument('output', type=Path, help='the complete bag to write (.mcap)')
    return ap


def _main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        if args.cmd == 'info':
            with RecordedBag(args.bag, args.namespace) as recorded:
                s = recorded.summary()
            print(json.dumps(s, indent=2) if args.json else format_info(s))
        elif args.cmd == 'analyze':
            result = analyze(args.bag, args.settle, args.until, args.namespace, args.bound)
            public = {k: v for k, v in result.items() if not k.startswith('_')}
            if args.out:
                files = plot(result, args.out)
                (args.out / 'analysis.json').write_text(json.dumps(public, indent=2) + '\n')
                public['files'] = [str(f) for f in files] + [str(args.out / 'analysis.json')]
            if args.json:
                print(json.dumps(public, indent=2))
            else:
                _print_analysis(public, args.settle, args.until)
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
