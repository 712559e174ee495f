"""SIGINT and SIGTERM stop a node between callbacks, and what it wrote is whole.

Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread is. A
recorder stopped with Ctrl-C while messages poured in could so be cut inside the ``mcap``
writer's ``add_message``, after the message was counted in the file's Statistics but
before it was stored: a bag whose summary said 457 ``/joint_states`` where its chunks held
456. SIGTERM (``docker stop``, systemd, ``ros2 launch``) killed the process without
writing the summary at all. `StopOnSignals` takes both signals between callbacks.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter

import pytest
import yaml
from helpers import spin_until
from mcap.reader import make_reader
from rclpy.node import Node
from std_msgs.msg import String

from omni_msgs_util import bag
from omni_msgs_util.signals import StopOnSignals

TOPIC = '/signal_test'


def test_a_signal_inside_stop_on_signals_is_a_request_not_an_exception():
    # the handlers it must put back: Python's own, unless the process was started with a
    # signal ignored (a job started in the background by a non-interactive shell ignores SIGINT)
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    with StopOnSignals() as stop:
        assert not stop
        os.kill(os.getpid(), signal.SIGTERM)
        total = sum(range(100_000))  # the interrupted work goes on to its end
        assert stop and stop.signal == signal.SIGTERM and total == 4_999_950_000
        with pytest.raises(KeyboardInterrupt):  # a second signal: stop now
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
    assert {sig: signal.getsignal(sig) for sig in before} == before
    assert before[signal.SIGTERM] is signal.SIG_DFL
    assert before[signal.SIGINT] in (signal.default_int_handler, signal.SIG_IGN)


BUSY_NODE = """
import sys, time
from pathlib import Path
from rclpy.node import Node
from omni_msgs_util.node_main import run_node

marks = Path(sys.argv[1])

class Busy(Node):
    def __init__(self):
        super().__init__('busy_node')
        self.create_timer(0.01, self.work)
        self.n = 0

    def work(self):
        marks.write_text(f'{self.n} begun')
        end = time.monotonic() + 0.5
        while time.monotonic() < end:  # Python work a signal can land in
            sum(range(1000))
        self.n += 1
        marks.write_text(f'{self.n} done')

raise SystemExit(run_node(Busy))
"""


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_run_node_stops_between_callbacks_not_inside_one(tmp_path, sig):
    """A node whose callback works 0.5 s in Python gets the signal in the middle of the
    work: the callback still finishes, then the process exits 0 (with rclpy's handler the
    SIGINT raised KeyboardInterrupt inside the callback, which never finished)."""
    marks = tmp_path / 'marks'
    proc = subprocess.Popen([sys.executable, '-c', BUSY_NODE, str(marks)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 30.0
        while time.monotonic() < end and not (marks.exists()
                                              and marks.read_text() == '1 begun'):
            time.sleep(0.005)
        time.sleep(0.2)  # inside the second callback's work
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert proc.returncode == 0, err
    assert marks.read_text() == '2 done', err


class Flood(Node):
    """Publishes numbered strings as fast as one timer goes."""

    def __init__(self, context) -> None:
        super().__init__('signal_flood', context=context)
        self.pub = self.create_publisher(String, TOPIC, 1000)
        self.sent = 0
        self.create_timer(0.0002, self.send)

    def send(self) -> None:
        for _ in range(20):
            self.pub.publish(String(data=f'{self.sent:08d}' + 'x' * 200))
            self.sent += 1


def record_until_signal(runner, flood: Flood, out, sig: int) -> tuple[int, str]:
    """``recorder_node`` in its own process, stopped by ``sig`` once its bag on disk holds
    more than 100 of the flood's messages (it is receiving, not only matched: on a loaded
    machine the first takes a while) and 5,000 more have gone out; its exit status and
    stderr."""
    proc = subprocess.Popen(
        [sys.executable, '-m', 'omni_msgs_util.recorder_node', '--ros-args',
         '-p', f'output:={out}', '-p', f'topics:=[{TOPIC}]', '-p', 'compression:=none'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert spin_until(runner.executor, lambda: flood.pub.get_subscription_count() > 0,
                          30.0)
        # each message is over 200 bytes; the recorder flushes its chunk every second
        assert spin_until(runner.executor,
                          lambda: out.exists() and out.stat().st_size > 100 * 200, 30.0)
        start = flood.sent
        assert spin_until(runner.executor, lambda: flood.sent > start + 5000, 30.0)
        proc.send_signal(sig)
        spin_until(runner.executor, lambda: proc.poll() is not None, 20.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate(timeout=10)
    return proc.returncode, err


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_recorder_stopped_by_a_signal_under_load_writes_a_whole_bag(runner, tmp_path,
                                                                      sig):
    """Twice: ``recorder_node`` in its own process records a flood (one timer publishing
    as fast as it goes), and the signal comes while the messages pour in. The process
    exits 0 and its bag is whole: the Statistics record, the rosbag2 metadata record and
    the chunks agree on every topic's count, and the sequence numbers run without a gap."""
    flood = runner.add(Flood(runner.context))
    for run in range(2):
        out = tmp_path / f'run{run}.mcap'
        code, err = record_until_signal(runner, flood, out, sig)
        assert code == 0, err
        summary = bag.bag_summary(out)  # the Statistics record
        stats = {t['name']: t['count'] for t in summary['topics']}
        with open(out, 'rb') as f:  # the mcap package's reader: chunks and metadata
            reader = make_reader(f)
            seqs = [m.sequence for _, ch, m in reader.iter_messages() if ch.topic == TOPIC]
            meta = [yaml.safe_load(m.metadata['serialized_metadata'])
                    for m in reader.iter_metadata() if m.name == 'rosbag2']
        recorded = {t['topic_metadata']['name']: t['message_count']
                    for t in meta[-1]['topics_with_message_count']}
        stored = Counter(m.topic for m in bag.read_messages(out))
        assert stored[TOPIC] > 100
        assert stats == dict(stored) == recorded == {TOPIC: len(seqs)}, \
            (stats, stored, recorded)
        assert seqs == list(range(len(seqs)))
