"""The commands the README and the docs show for the recorder, the player, omni-bag,
omni-launch and omni-demo, run as a user types them after `make demo`.

Each command is read out of the page that shows it (README.md, docs/*.md, the packages'
READMEs: an edit that breaks a command breaks its test) and runs as a subprocess with only
a plain PATH (not the virtualenv's bin), HOME and the ROS_* variables
(`helpers.plain_shell_env`: no AMENT_PREFIX_PATH, which only the Makefile exports), in a
folder laid out as the repository after `make demo` (``.venv`` and ``ros_ws`` linked, an
empty ``runs/``), so everything the commands write stays in a temporary folder. The checks
are on what each command does: the bags written, what is printed, the files made, the
messages that reach a subscriber in this process (real rclpy and DDS, loopback only).
"""

from __future__ import annotations

import csv
import json
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import RELIABLE, plain_shell_env
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbag2_rules import check_bag
from std_msgs.msg import Float64MultiArray

from omni_ddpg_agent.ros.runner import Runner
from omni_msgs_util import bag
from omni_msgs_util.analysis import analyze

REPO = Path(__file__).resolve().parents[2]
README = (REPO / 'README.md').read_text()
DOCS = {p.name: p.read_text() for p in sorted((REPO / 'docs').glob('*.md'))}
BAGS_DOC = DOCS['bags.md']
BAG_README = (REPO / 'ros_ws' / 'src' / 'omni_msgs_util' / 'README.md').read_text()

pytestmark = pytest.mark.skipif(
    not (Path(sys.prefix) / 'bin' / 'omni-bag').is_file(),
    reason='needs the virtualenv `make` creates (its console scripts)')

ODOM_PERIOD_NS = 20_000_000  # sim_node's 50 Hz


# -- the commands, read out of the READMEs -------------------------------------------------

def section(text: str, heading: str) -> str:
    """The text under ``heading`` (a line such as ``## Bags``) up to the next heading of
    the same or a higher level."""
    level = heading.split()[0]
    match = re.search(rf'^{re.escape(heading)}\n(.*?)(?=^#{{1,{len(level)}}} |\Z)', text,
                      re.M | re.S)
    assert match, f'no section {heading!r}'
    return match.group(1)


def fenced_commands(text: str) -> list[list[str]]:
    """The command lines of the ```bash blocks in ``text``, split as the shell splits them
    (comments dropped, continuation lines joined)."""
    out = []
    for block in re.findall(r'^```bash\n(.*?)^```', text, re.M | re.S):
        for line in block.replace('\\\n', ' ').splitlines():
            words = shlex.split(line, comments=True)
            if words:
                out.append(words)
    return out


def inline_commands(text: str, program: str) -> list[list[str]]:
    """The inline code spans of ``text`` that run ``program`` (``make``, ``.venv/bin/x``)."""
    prose = re.sub(r'^```.*?^```', '', text, flags=re.M | re.S)  # fenced blocks out
    spans = re.findall(r'`([^`]+)`', prose.replace('\n', ' '))
    return [shlex.split(s) for s in spans if s.split()[0] == program]


def by_program(commands: list[list[str]]) -> dict[str, list[str]]:
    """Commands keyed by program (``recorder_node``) or program and subcommand
    (``omni-bag info``); one command per key."""
    out: dict[str, list[str]] = {}
    for words in commands:
        name = Path(words[0]).name
        key = f'{name} {words[1]}' if name == 'omni-bag' else name
        assert key not in out, f'two commands for {key}: a test for each is needed'
        out[key] = words
    return out


def distinct(commands: list[list[str]]) -> list[list[str]]:
    """``commands`` without repeats (a command the README and a docs page both show is one
    command, run once)."""
    return [list(c) for c in dict.fromkeys(map(tuple, commands))]


BAGS = by_program(fenced_commands(section(BAGS_DOC, '## Bags')))
LAUNCH = distinct([c for text in (README, *DOCS.values())
                   for c in inline_commands(text, '.venv/bin/omni-launch')])
DEMO_HELP = distinct([c for text in (README, *DOCS.values())
                      for c in inline_commands(text, '.venv/bin/omni-demo')])
MAKE_DEMO = [c for c in inline_commands(README, 'make') + fenced_commands(
    section(README, '## Quick start')) if c[:2] == ['make', 'demo']]
BAG_TEMPLATES = by_program(fenced_commands(section(BAG_README, '## `omni-bag`')))


def test_the_readmes_show_the_commands_these_tests_run():
    # A command added to one of these places needs a test here.
    assert sorted(BAGS) == ['omni-bag analyze', 'omni-bag export', 'omni-bag info',
                            'player_node', 'recorder_node']
    assert all(c[0] == f'.venv/bin/{c[0].split("/")[-1]}' for c in BAGS.values())
    assert [c[:2] for c in LAUNCH] == [['.venv/bin/omni-launch', 'run_policy']]
    assert DEMO_HELP == [['.venv/bin/omni-demo', '--help']]
    assert set(map(tuple, MAKE_DEMO)) == {('make', 'demo'),
                                          ('make', 'demo', 'DEMO_ARGS=--policy shipped')}
    assert sorted(BAG_TEMPLATES) == ['omni-bag analyze', 'omni-bag export', 'omni-bag info',
                                     'omni-bag recover']
    # the bag the recorder writes is the one the other commands read
    output = arg(BAGS['recorder_node'], 'output')
    assert [BAGS[k][2] for k in ('omni-bag info', 'omni-bag analyze', 'omni-bag export')] \
        == [output] * 3
    assert arg(BAGS['player_node'], 'bag') == output


def arg(words: list[str], name: str) -> str:
    """The value of ``-p name:=value`` (ROS arguments) or ``name:=value`` (omni-launch)."""
    values = [w.split(':=', 1)[1] for w in words if w.startswith(f'{name}:=')]
    assert len(values) == 1, (name, words)
    return values[0]


# -- a folder laid out as the repository after `make demo` ---------------------------------

@pytest.fixture(scope='module')
def layout(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp('checkout')
    (root / '.venv').symlink_to(sys.prefix, target_is_directory=True)
    (root / 'ros_ws').symlink_to(REPO / 'ros_ws', target_is_directory=True)
    (root / 'runs').mkdir()
    return root


def run(words: list[str], cwd: Path, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """``words`` as typed in a plain shell in ``cwd``."""
    return subprocess.run(words, cwd=cwd, env=plain_shell_env(), capture_output=True,
                          text=True, timeout=timeout)


def start(words: list[str], cwd: Path, log: Path) -> subprocess.Popen:
    """``words`` started in a plain shell in ``cwd``, stdout to ``log``.out and stderr to
    ``log``.err (files: a chatty process never blocks on a full pipe)."""
    with open(log.with_suffix('.out'), 'w') as out, open(log.with_suffix('.err'), 'w') as err:
        return subprocess.Popen(words, cwd=cwd, env=plain_shell_env(), stdout=out, stderr=err)


def logs(log: Path) -> tuple[str, str]:
    return log.with_suffix('.out').read_text(), log.with_suffix('.err').read_text()


class Listener(Node):
    """What reaches a subscriber of this process: /odom as sent (the wire bytes) and
    /wheel_cmd."""

    def __init__(self, context) -> None:
        super().__init__('readme_listener', context=context)
        self.odom: list[bytes] = []
        self.odom_at: list[float] = []
        self.wheel_cmd = 0
        self.create_subscription(Odometry, 'odom', self._odom, RELIABLE, raw=True)
        self.create_subscription(Float64MultiArray, 'wheel_cmd', self._cmd, RELIABLE)

    def _odom(self, data: bytes) -> None:
        self.odom.append(bytes(data))
        self.odom_at.append(time.monotonic())

    def _cmd(self, _msg) -> None:
        self.wheel_cmd += 1

    def subscribers(self, topic: str, node: str) -> int:
        return sum(1 for e in self.get_subscriptions_info_by_topic(topic)
                   if e.node_name == node)


def stamp_ns(data: bytes) -> int:
    s = deserialize_message(data, Odometry).header.stamp
    return s.sec * 10**9 + s.nanosec


@pytest.fixture(scope='module')
def system_run(layout, tmp_path_factory):
    """The Bags section's recorder and the omni-launch set-up, each in a plain shell, run
    together; once both recorders subscribe, 12 s more of the running system (600 /odom
    messages heard by a listener in this process), then both are stopped with Ctrl-C
    (SIGINT)."""
    logdir = tmp_path_factory.mktemp('logs')
    recorder_cmd, launch_cmd = BAGS['recorder_node'], LAUNCH[0]
    with Runner() as r:
        listener = r.add(Listener(r.context))
        recorder = start(recorder_cmd, layout, logdir / 'recorder')
        launch = start(launch_cmd, layout, logdir / 'launch')
        try:
            # both recorders subscribed (omni-launch's and the Bags section's), the agent
            # commanding
            assert r.spin_until(lambda: listener.subscribers('/odom', 'recorder_node') >= 2
                                and listener.wheel_cmd > 0, 120.0), \
                (logs(logdir / 'recorder'), logs(logdir / 'launch'))
            # 600 more heard here, of which each recorder must have 400: a subscription
            # is matched by the publisher a little after this process sees it (1-2 s on 2
            # busy cores, where the recorder had 367 of 400)
            n = len(listener.odom)
            assert r.spin_until(lambda: len(listener.odom) >= n + 600, 60.0)
            for proc in (recorder, launch):
                proc.send_signal(signal.SIGINT)
            r.spin_until(lambda: recorder.poll() is not None and launch.poll() is not None,
                         60.0)
        finally:
            for proc in (recorder, launch):
                if proc.poll() is None:
                    proc.kill()
                    proc.wait(10)
        heard = list(listener.odom)
    return {'recorder': (recorder.returncode, *logs(logdir / 'recorder')),
            'launch': (launch.returncode, *logs(logdir / 'launch')),
            'heard': heard}


def test_omni_launch_run_policy_records_a_complete_bag(system_run, layout):
    code, out, err = system_run['launch']
    assert code == 0, err
    assert 'omni-launch run_policy: recorder_node, sim_node, reference_node, agent_node' in out
    path = layout / arg(LAUNCH[0], 'bag')
    check_bag(path)  # what `ros2 bag info` reads: summary, footer, rosbag2 metadata
    msgs = list(bag.read_messages(path))  # complete: a cut file raises
    counts = {t: sum(1 for m in msgs if m.topic == t) for t in ('/odom', '/wheel_cmd',
                                                                '/reference')}
    # at least 400 /odom of the 600 heard after both recorders subscribed and the agent
    # commanded: a command and a reference answer each (a few may still be in flight at
    # Ctrl-C)
    assert min(counts.values()) >= 390, counts
    # every /odom this process heard is in the bag, as sent, up to the last one before
    # Ctrl-C (the recorder takes what is in flight after the other nodes are gone)
    odom = [m.data for m in msgs if m.topic == '/odom']
    heard = system_run['heard']
    assert len(heard) > 400 and set(heard) <= set(odom)
    # the policy the command names drove the robot: the shipped circle actor's figures
    result = analyze(path)
    assert result['pairs'] > 200 and result['metrics']['rmse_m'] < 0.03, result['metrics']


def test_recorder_records_from_a_plain_shell(system_run, layout):
    code, _, err = system_run['recorder']
    assert code == 0, err
    assert 'cannot record' not in err
    path = layout / arg(BAGS['recorder_node'], 'output')
    check_bag(path)
    mine = [m.data for m in bag.read_messages(path, ['/odom'])]
    assert len(mine) >= 400
    # from the first message it heard on, the bytes omni-launch's own recorder holds (two
    # recorders in two processes agree: neither lost a message the other got) ...
    theirs = [m.data for m in bag.read_messages(layout / arg(LAUNCH[0], 'bag'), ['/odom'])]
    i = theirs.index(mine[0])
    assert theirs[i:i + len(mine)] == mine
    # ... on the simulator's ticks: a tick the busy simulator skipped is missing from both
    # bags (the fixed rate's own figures: bench/fixed_rate.py), never from one
    stamps = np.array([stamp_ns(d) for d in mine])
    steps = np.diff(stamps)
    assert np.all(steps > 0) and np.all(steps % ODOM_PERIOD_NS == 0), steps
    topics = {t['name'] for t in bag.bag_summary(path)['topics'] if t['count']}
    assert {'/odom', '/joint_states', '/wheel_cmd', '/reference', '/episode_start'} <= topics


def recorded_bag(layout: Path) -> Path:
    return layout / arg(BAGS['recorder_node'], 'output')


def test_omni_bag_info_prints_the_topics(system_run, layout):
    proc = run(BAGS['omni-bag info'], layout)
    assert proc.returncode == 0, proc.stderr
    summary = bag.bag_summary(recorded_bag(layout))
    assert summary['topics']
    for t in summary['topics']:
        assert (f"Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
                'Serialization Format: cdr') in proc.stdout
    n = sum(t['count'] for t in summary['topics'])
    assert re.search(rf'^Messages: +{n}$', proc.stdout, re.M), proc.stdout


def test_omni_bag_analyze_writes_the_analysis_and_plots(system_run, layout):
    words = BAGS['omni-bag analyze']
    out = layout / words[words.index('--out') + 1]
    proc = run(words, layout)
    assert proc.returncode == 0, proc.stderr
    result = json.loads((out / 'analysis.json').read_text())
    assert result['pairs'] > 100 and result['metrics']['rmse_m'] < 0.03, result
    here = analyze(recorded_bag(layout))
    assert (result['pairs'], result['metrics']) == (here['pairs'], here['metrics'])
    assert (f"{result['pairs']} odometry/reference pairs in the last episode: RMSE "
            f"{100 * result['metrics']['rmse_m']:.2f} cm") in proc.stdout
    for name in ('path.png', 'error.png', 'wheel_cmd.png'):
        data = (out / name).read_bytes()
        assert data.startswith(b'\x89PNG\r\n\x1a\n') and len(data) > 10_000, name


def test_omni_bag_export_writes_a_csv_per_topic(system_run, layout):
    words = BAGS['omni-bag export']
    out = layout / words[words.index('--out') + 1]
    proc = run(words, layout)
    assert proc.returncode == 0, proc.stderr
    counts = {t['name']: t['count'] for t in bag.bag_summary(recorded_bag(layout))['topics']
              if t['count']}
    files = sorted(out / (name.strip('/').replace('/', '__') + '.csv') for name in counts)
    assert proc.stdout.split() == [str(f.relative_to(layout)) for f in files]
    for name, count in counts.items():
        with open(out / (name.strip('/').replace('/', '__') + '.csv'), newline='') as f:
            assert sum(1 for _ in csv.DictReader(f)) == count, name
    with open(out / 'odom.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    first = deserialize_message(next(bag.read_messages(recorded_bag(layout), ['/odom'])).data,
                                Odometry)
    assert float(rows[0]['pose.pose.position.x']) == first.pose.pose.position.x
    assert int(rows[0]['header.stamp.nanosec']) == first.header.stamp.nanosec


@pytest.mark.slow  # it plays the bag in its own time (about 10 s)
def test_player_publishes_the_bag_with_its_timing_and_ends(system_run, layout, runner):
    words = BAGS['player_node']
    rate = float(arg(words, 'rate'))
    listener = runner.add(Listener(runner.context))
    proc = subprocess.Popen(words, cwd=layout, env=plain_shell_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # it ends by itself once the bag is played and acknowledged
        assert runner.spin_until(lambda: proc.poll() is not None, 120.0)
        runner.spin_for(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.communicate(timeout=10)[1]
    assert proc.returncode == 0, err
    msgs = list(bag.read_messages(recorded_bag(layout)))
    assert f'played {len(msgs)} messages' in err
    # every /odom of the bag reached this process, in order, as recorded, although the
    # player is a new participant that discovery takes a while to match
    odom = [m for m in msgs if m.topic == '/odom']
    assert listener.odom == [m.data for m in odom]
    span = (odom[-1].log_time_ns - odom[0].log_time_ns) / 1e9
    assert listener.odom_at[-1] - listener.odom_at[0] == pytest.approx(span / rate, abs=0.3)


@pytest.mark.parametrize('key', sorted(BAG_TEMPLATES))
def test_omni_bag_commands_of_its_readme(system_run, layout, key):
    """omni_msgs_util's README shows omni-bag's forms with placeholders: each is run with
    them filled in, `recover` on a copy of the recorded bag cut in its middle."""
    source = recorded_bag(layout)
    cut = layout / 'runs' / 'cut.mcap'
    fill = {'BAG': str(source.relative_to(layout)), 'DIR': f'runs/{key.split()[1]}_out',
            '[--json]': '--json', 'OUT.mcap': 'runs/recovered.mcap'}
    if key == 'omni-bag recover':
        data = source.read_bytes()
        cut.write_bytes(data[: len(data) // 2])
        fill['BAG'] = str(cut.relative_to(layout))
    words = BAG_TEMPLATES[key]
    assert words[0] == 'omni-bag'
    unknown = [w for w in words[2:] if re.match(r'\[|[A-Z]{2,}', w)]
    assert set(unknown) <= set(fill), f'a placeholder this test cannot fill: {unknown}'
    words = ['.venv/bin/omni-bag', *[fill.get(w, w) for w in words[1:]]]
    proc = run(words, layout)
    assert proc.returncode == 0, proc.stderr
    out = layout / fill['DIR']
    if key == 'omni-bag info':
        assert 'Topic: /odom | Type: nav_msgs/msg/Odometry' in proc.stdout
    elif key == 'omni-bag analyze':
        result = json.loads(proc.stdout)
        assert result['metrics'] == analyze(source)['metrics']
        assert sorted(Path(f).name for f in result['files']) == [
            'analysis.json', 'error.png', 'path.png', 'wheel_cmd.png']
        assert all((layout / f).stat().st_size > 100 for f in result['files'])
    elif key == 'omni-bag export':
        assert (out / 'odom.csv').stat().st_size > 10_000
    else:
        saved = list(bag.read_messages(cut, tolerate_truncation=True))
        recovered = list(bag.read_messages(layout / fill['OUT.mcap']))  # complete
        assert 0 < len(recovered) == len(saved) < len(list(bag.read_messages(source)))
        first = proc.stdout.splitlines()[0]
        assert re.fullmatch(rf"{len(saved)} messages of \d+ intact chunks saved to "
                            rf"{re.escape(fill['OUT.mcap'])}", first), proc.stdout
        assert 'summary section:' in proc.stdout  # a cut file: no summary, and it says so
        def key(m):
            return m.log_time_ns, m.topic, m.data

        assert sorted(map(key, recovered)) == sorted(map(key, saved))  # log-time order
        check_bag(layout / fill['OUT.mcap'])


# -- omni-demo -------------------------------------------------------------------------------

def test_omni_demo_help_shows_the_options_the_readme_names(layout):
    proc = run(DEMO_HELP[0], layout, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('usage: omni-demo')
    quick = section(README, '## Quick start')
    named = set(re.findall(r"DEMO_ARGS='([^']+)'", quick)) | set(re.findall(r"`'(--[a-z-]+)'`",
                                                                          quick))
    named |= set(re.findall(r'`(--[a-z-]+)`', quick))
    assert {'--policy shipped', '--task point', '--fixed-rate', '--no-general'} <= named
    for option in named:
        assert re.search(rf'\s{option.split()[0]}\b', proc.stdout), option
    assert "'shipped'" in proc.stdout and '{circle,point}' in proc.stdout


def make_recipe(make_words: list[str]) -> list[str]:
    """What ``make demo ...`` runs (``make -n``: printed, not run): the command a user
    types in place of it."""
    if shutil.which('make', path=plain_shell_env()['PATH']) is None:
        pytest.skip('no make on the plain PATH')
    proc = subprocess.run([make_words[0], '-n', *make_words[1:]], cwd=REPO,
                          env=plain_shell_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return shlex.split(proc.stdout.strip().splitlines()[-1])


def check_demo(proc: subprocess.CompletedProcess, layout: Path, policy: str) -> Path:
    """The demo's tables and its run folder: the bag of the first run, its analysis."""
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    rmse = {m.group(1): float(m.group(2)) for m in re.finditer(
        r'^(\S+ / \S+) +([0-9.]+) ', out, re.M)}
    assert set(rmse) == {f'{policy} / circle', 'pid / circle', 'general_ddpg / circle',
                         'general_ddpg / waypoints', 'pid / waypoints'}, out
    assert rmse[f'{policy} / circle'] <= 3.0 and rmse['general_ddpg / circle'] <= 1.0, rmse
    folder = layout / re.search(r'^run folder (runs/demo-[0-9-]+):', out, re.M).group(1)
    path = folder / 'ros_run.mcap'
    check_bag(path)
    result = json.loads((folder / 'analysis' / 'analysis.json').read_text())
    assert f"(RMSE {100 * result['metrics']['rmse_m']:.2f} cm" in out
    assert result['pairs'] >= 999  # 20 s at 50 Hz, lockstep
    for name in ('path.png', 'error.png', 'wheel_cmd.png'):
        assert (folder / 'analysis' / name).stat().st_size > 10_000
    return folder


@pytest.mark.slow  # the demo's nodes run in make test through tests/ros and test_launch
def test_make_demo_with_the_shipped_policy(layout):
    make_words = next(c for c in MAKE_DEMO if len(c) > 2)
    words = make_recipe(make_words)
    assert words == ['.venv/bin/omni-demo', *shlex.split(make_words[2].split('=', 1)[1])]
    proc = run(words, layout, timeout=300)
    check_demo(proc, layout, 'circle_ddpg')
    assert re.search(r'^policy: .*/policies/circle_ddpg\.pt$', proc.stdout, re.M)


@pytest.mark.slow
def test_make_demo_trains_then_runs(layout):
    words = make_recipe(next(c for c in MAKE_DEMO if len(c) == 2))
    assert words == ['.venv/bin/omni-demo']
    proc = run(words, layout, timeout=900)
    folder = check_demo(proc, layout, 'actor')
    assert re.search(r'^trained \d+ steps in', proc.stdout, re.M), proc.stdout
    assert (folder / 'actor.pt').stat().st_size > 10_000
    assert re.search(rf'^policy: {re.escape(str(folder.relative_to(layout)))}/actor\.pt$',
                     proc.stdout, re.M)
