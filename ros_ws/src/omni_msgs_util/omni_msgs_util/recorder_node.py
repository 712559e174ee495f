"""recorder_node: records topics to an MCAP bag in rosbag2's format, without deserialising.

Raw subscriptions hand over the CDR bytes and the message info; each message is written
with log time = receive time and publish time = send time (ns). Topics whose type is not
known in advance are subscribed as soon as discovery reports one. The file is flushed to
disk every ``flush_period`` s; a recorder killed with SIGKILL loses at most the data since
(``omni-bag recover`` turns what it left into a complete bag). An unwritable path stops
the node at start-up with a clear message; a full disk during the run is logged as an
error and ends the recording (the node shuts down with exit status 1).

A topic it was asked to record but cannot (no message definition or no Python message
class for its type) is an error, not a warning: for the system's topics the node does
not start (exit status 2), for a topic whose type discovery reports later the recording
ends (exit status 1); either way the message names the type and where its definition was
looked for.
"""

from __future__ import annotations

import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from . import bag, topics
from .node_tools import ParameterError, check_no_unknown_parameters, declare, ensure, run_node

#: The system's topics (in the root namespace) and their types, from `topics.TYPES`.
SYSTEM_TOPICS = {topics.absolute(name): type_name for name, type_name in topics.TYPES.items()}


def message_class(type_name: str):
    import importlib
    pkg, name = bag.split_type(type_name)
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class RecordError(RuntimeError):
    """A topic that was asked for cannot be recorded; the message says which and why."""


class RecorderNode(Node):
    """The recorder; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder_node', **kwargs)
        default_out = time.strftime('runs/bag-%Y%m%d-%H%M%S.mcap')
        output = declare(self, 'output', default_out,
                         'bag path: a .mcap file, or a folder with folder:=true')
        wanted = declare(self, 'topics', list(SYSTEM_TOPICS), 'topics to record')
        ensure(len(wanted) > 0, 'topics', 'must name at least one topic')
        folder = declare(self, 'folder', False, 'write a bag folder with metadata.yaml')
        compression = declare(self, 'compression', 'none', "'none' or 'zstd' chunks")
        chunk_size = declare(self, 'chunk_size', 262144, 'bytes per MCAP chunk')
        ensure(chunk_size >= 1024, 'chunk_size', 'must be >= 1024')
        self.flush_period = declare(self, 'flush_period', 1.0, 's between flushes to disk')
        ensure(self.flush_period > 0, 'flush_period', 'must be positive')
        check_no_unknown_parameters(self, ('use_sim_time',))
        self.wanted = [topics.absolute(t) for t in wanted]
        for topic in self.wanted:  # before any file is made: every known type is recordable
            if topic in SYSTEM_TOPICS:
                try:
                    self._check_recordable(topic, SYSTEM_TOPICS[topic])
                except RecordError as err:
                    raise ParameterError(f"parameter 'topics': {err}") from None
        out = Path(output)
        try:
            if not folder:
                out.parent.mkdir(parents=True, exist_ok=True)
            self.writer = bag.BagWriter(out, compression=compression, chunk_size=chunk_size,
                                        folder=folder)
        except (bag.BagError, OSError) as err:
            raise ParameterError(f"parameter 'output': {err}") from None
        self.received = dict.fromkeys(self.wanted, 0)
        self.failed: str | None = None
        self.closed = False
        self._subs = {}
        self._subscribe_known()
        self.create_timer(0.5, self._discover)
        self.create_timer(self.flush_period, self._flush)
        self.get_logger().info(f'recording {len(self.wanted)} topics to {self.writer.file_path}')

    @staticmethod
    def _check_recordable(topic: str, type_name: str):
        """The message class of a topic's type, once its definition is known to be found;
        raises `RecordError` naming the type and where it looked."""
        try:
            bag.compose_schema(type_name)
            return message_class(type_name)
        except (ImportError, AttributeError, bag.BagError) as err:
            raise RecordError(f'cannot record {topic} ({type_name}): {err}') from None

    def _subscribe(self, topic: str, type_name: str) -> None:
        try:  # add_topic composes the schema: BagError names what it could not find
            cls = message_class(type_name)
            self.writer.add_topic(topic, type_name, [bag.qos_profile(
                durability='transient_local' if topics.is_latched(topic) else 'volatile')])
        except (ImportError, AttributeError, bag.BagError) as err:
            self._fail(f'cannot record {topic} ({type_name}): {err}')
            return
        qos = topics.latched(1000) if topics.is_latched(topic) else topics.reliable(1000)
        if topic == topics.CLOCK:  # best effort takes clocks from either kind of publisher
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)

        def callback(data: bytes, info: dict, topic: str = topic) -> None:
            self._on_message(topic, data, info)

        self._subs[topic] = self.create_subscription(cls, topic, callback, qos, raw=True)

    def _subscribe_known(self) -> None:
        for topic in self.wanted:
            if topic in SYSTEM_TOPICS:
                self._subscribe(topic, SYSTEM_TOPICS[topic])

    def _discover(self) -> None:
        if self.failed or self.closed:
            return
        missing = [t for t in self.wanted if t not in self._subs]
        if not missing:
            return
        for name, types in self.get_topic_names_and_types():
            if name in missing and types and not self.failed:
                self._subscribe(name, types[0])

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if self.failed or self.closed:
            return
        receive = int(info.get('received_timestamp') or time.time_ns())
        send = int(info.get('source_timestamp') or receive)
        try:
            self.writer.write(topic, data, receive, send)
        except bag.BagError as err:
            self._fail(str(err))
            return
        self.received[topic] += 1

    def _flush(self) -> None:
        if self.failed or self.closed:
            return
        try:
            self.writer.flush()
        except OSError as err:
            self._fail(f'cannot write {self.writer.file_path}: {err.strerror}')

    def _fail(self, message: str) -> None:
        self.failed = message
        self.get_logger().error(f'recording stopped: {message}')
        if self.context.ok():
            rclpy.try_shutdown(context=self.context)

    def close(self) -> None:
        """Finish the file (summary, metadata); safe to call twice. What arrives later is
        not recorded."""
        self.closed = True
        try:
            self.writer.close()
        except bag.BagError as err:
            self.get_logger().error(str(err))

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    holder: dict[str, RecorderNode] = {}

    def factory() -> RecorderNode:
        holder['node'] = RecorderNode()
        return holder['node']

    code = run_node(factory, args)
    node = holder.get('node')
    return 1 if node is not None and node.failed else code


if __name__ == '__main__':
    raise SystemExit(main())
