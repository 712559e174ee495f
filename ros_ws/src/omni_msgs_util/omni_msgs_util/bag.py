"""MCAP bags in rosbag2's format (ROS-free: reads .msg files, writes with `mcap`).

What rosbag2 (Jazzy: ``rosbag2_storage_mcap``, ``rosbag2_storage``, ``rosbag2_cpp``)
writes, and so what this writes:

* profile ``ros2``; one schema per message type, named by the type
  (``nav_msgs/msg/Odometry``), encoding ``ros2msg``, whose text is composed as
  rosbag2's ``LocalMessageDefinitionSource::get_full_text`` does (`compose_schema`): the
  type's ``.msg`` file as read, then for each dependency once, depth first in sorted
  order, ``"\\n"``, a line of 80 ``=``, a line ``MSG: pkg/Type`` and its ``.msg`` file;
* channels with message encoding ``cdr`` and metadata ``offered_qos_profiles`` (a YAML
  string holding the sequence of profiles in the version-9 form, `qos_profile`) and
  ``topic_type_hash`` (the RIHS01 hash from the type's installed ``.json``);
* messages with log time = receive time and publish time = send time, ns;
* a Metadata record ``rosbag2`` whose ``serialized_metadata`` is the bare BagMetadata
  YAML map (``version: 9`` at its top, as ``MCAPStorage::update_metadata`` writes it),
  the Statistics record, chunk and message indexes (chunks of ``chunk_size`` bytes,
  zstd-compressed if asked);
* optionally a bag folder: ``<name>/<name>_0.mcap`` beside ``metadata.yaml``, the same
  map under ``rosbag2_bagfile_information`` (as ``MetadataIo::write_metadata``).

Message definitions are looked for in every prefix of ``AMENT_PREFIX_PATH``, then in
the running interpreter's prefix and the prefix of the message package's Python module
(`share_dirs`), so a plain shell finds those of the environment the project is
installed in.

Reading (`mcap_read` does the parsing) checks the summary section by the footer's CRC and
each chunk by its own, so a damaged bag is a BagError naming the file and the damage, not
wrong messages. A writer killed mid-run leaves every complete chunk readable; `recover`
rewrites the intact chunks of a cut or damaged file (a flipped bit anywhere) into a
complete one.
"""

from __future__ import annotations

import heapq
import importlib.util
import mmap
import os
import re
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.records import Channel, ChunkIndex, Schema
from mcap.summary import Summary
from mcap.writer import CompressionType, Writer

from . import mcap_read

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
DELIMITER = '=' * 80


class BagError(RuntimeError):
    """A bag that cannot be read or written; the message says which and why."""


# --- message definitions -------------------------------------------------------------------

def share_dirs(package: str | None = None) -> list[Path]:
    """Where ``.msg`` files are looked for, in order: ``<prefix>/share`` of every prefix on
    AMENT_PREFIX_PATH (a sourced install or workspace), of the running interpreter's prefix
    (the virtualenv that the ROS wheels install into), and, with ``package``, of the prefix
    that the package's Python module is installed in (found without importing it)."""
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if p]
    prefixes.append(Path(sys.prefix))
    if package:
        try:
            spec = importlib.util.find_spec(package)
        except (ImportError, ValueError):
            spec = None
        for loc in (spec.submodule_search_locations or []) if spec else []:
            # <prefix>/lib/pythonX.Y/site-packages/<package>
            parents = Path(loc).resolve().parents
            if len(parents) > 3:
                prefixes.append(parents[3])
    dirs: list[Path] = []
    for p in prefixes:
        if p / 'share' not in dirs:
            dirs.append(p / 'share')
    return dirs


def _msg_file(pkg: str, name: str, dirs: list[Path] | None) -> Path:
    dirs = dirs if dirs is not None else share_dirs(pkg)
    for d in dirs:
        f = d / pkg / 'msg' / f'{name}.msg'
        if f.is_file():
            return f
    raise BagError(f'no definition of {pkg}/msg/{name} (looked for {pkg}/msg/{name}.msg '
                   f'under {", ".join(str(d) for d in dirs)})')


def split_type(type_name: str) -> tuple[str, str]:
    """'nav_msgs/msg/Odometry' or 'nav_msgs/Odometry' -> ('nav_msgs', 'Odometry')."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 3 and parts[1] in ('srv', 'action'):
        raise BagError(f'{type_name} is not a message type (pkg/msg/Type): service and '
                       'action types are not recorded')
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f'not a message type name: {type_name!r}')


def dependencies(text: str, package: str) -> set[str]:
    """'pkg/Type' of every non-primitive field type in a .msg text."""
    deps = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        ftype = re.sub(r'\[.*\]$', '', ftype)  # arrays: T[], T[3], T[<=3]
        ftype = re.sub(r'<=\d+$', '', ftype)   # bounded strings
        if ftype in PRIMITIVES:
            continue
        if '/' not in ftype:
            ftype = 'std_msgs/Header' if ftype == 'Header' else f'{package}/{ftype}'
        deps.add(ftype)
    return deps


def compose_schema(type_name: str, dirs: list[Path] | None = None) -> str:
    """The ``ros2msg`` schema text of a type, composed as rosbag2 composes it
    (``local_message_definition_source.cpp``, ``get_full_text``): each ``.msg`` text as
    read, trailing newline kept; after it, for each dependency not yet written, depth
    first in sorted order, ``"\\n"`` + a line of 80 ``=`` + ``MSG: pkg/Type`` + its text.

    :param dirs: the ``share`` folders to look in (default: `share_dirs`).
    """
    pkg, name = split_type(type_name)
    seen: set[str] = set()

    def full_text(text: str, package: str) -> str:
        for dep in sorted(dependencies(text, package)):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, dname = split_type(dep)
            dtext = _msg_file(dpkg, dname, dirs).read_text()
            text += f'\n{DELIMITER}\nMSG: {dep}\n' + full_text(dtext, dpkg)
        return text

    return full_text(_msg_file(pkg, name, dirs).read_text(), pkg)


def type_hash(type_name: str, dirs: list[Path] | None = None) -> str:
    """The RIHS01 type hash from the type's installed description (``.json``), or ''."""
    import json
    pkg, name = split_type(type_name)
    for d in dirs if dirs is not None else share_dirs(pkg):
        f = d / pkg / 'msg' / f'{name}.json'
        if f.is_file():
            for h in json.loads(f.read_text()).get('type_hashes', []):
                if h.get('type_name') == f'{pkg}/msg/{name}':
                    return h['hash_string']
    return ''


#: rmw's RMW_DURATION_INFINITE, as rosbag2 writes a duration: ``{sec, nsec}``.
INFINITE = {'sec': 9223372036, 'nsec': 854775807}
#: The policy names of rmw's ``rmw_qos_*_policy_to_str`` (plus rosbag2's ``unknown``), by the
#: enum values that metadata versions before 9 wrote instead (rmw/types.h).
QOS_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                   5: 'best_available'},
}


def qos_profile(reliability: str = 'reliable', durability: str = 'volatile',
                depth: int = 10, history: str = 'keep_last',
                deadline: dict[str, int] | None = None, lifespan: dict[str, int] | None = None,
                liveliness: str = 'automatic',
                liveliness_lease_duration: dict[str, int] | None = None,
                avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 writes it at metadata version 9
    (``rosbag2_storage/src/rosbag2_storage/qos.cpp``): keys in its order, policies by name
    (`QOS_NAMES`), durations as ``{sec, nsec}`` (default: infinite). A profile read from
    the ROS graph has history ``unknown`` and depth 0, as Jazzy records them too."""
    policies = {'history': history, 'reliability': reliability, 'durability': durability,
                'liveliness': liveliness}
    for key, value in policies.items():
        if value not in QOS_NAMES[key].values():
            raise BagError(f'{key} must be one of {sorted(set(QOS_NAMES[key].values()))}, '
                           f'got {value!r}')
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise BagError(f'depth must be an integer >= 0, got {depth!r}')

    def duration(d: dict[str, int] | None) -> dict[str, int]:
        return dict(INFINITE) if d is None else {'sec': int(d['sec']), 'nsec': int(d['nsec'])}

    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': duration(deadline),
            'lifespan': duration(lifespan), 'liveliness': liveliness,
            'liveliness_lease_duration': duration(liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}


def adapt_offer(profiles: list[dict[str, Any]]) -> dict[str, Any]:
    """The profile a player offers for a topic recorded with ``profiles``, by rosbag2's rule
    (``Rosbag2QoS::adapt_offer_to_recorded_offers``): when every recorded profile agrees on
    the policies that decide compatibility (reliability, durability, deadline, liveliness
    and its lease), that profile; otherwise, or with none recorded, the default (reliable,
    volatile). Depth: 1 for a transient-local topic (the last value, as the system latches),
    else 100 (rosbag2 takes 10; a replay at a high rate should not drop)."""
    keys = ('reliability', 'durability', 'deadline', 'liveliness', 'liveliness_lease_duration')
    base = qos_profile()
    if profiles and all(all(p.get(k) == profiles[0].get(k) for k in keys) for p in profiles):
        base.update({k: profiles[0][k] for k in keys if k in profiles[0]})
    if base['reliability'] not in ('reliable', 'best_effort'):
        base['reliability'] = 'reliable'
    if base['durability'] not in ('volatile', 'transient_local'):
        base['durability'] = 'volatile'
    base['depth'] = 1 if base['durability'] == 'transient_local' else 100
    return base


# libyaml's safe loader and dumper where PyYAML has them (the same documents, several times
# faster: a recovered or recorded bag dumps and loads one QoS string per topic)
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def _dump(obj: Any) -> str:
    return yaml.dump(obj, Dumper=_DUMPER, sort_keys=False)


def qos_yaml(profiles: list[dict[str, Any]]) -> str:
    """The channel metadata ``offered_qos_profiles``: a YAML string of the sequence."""
    return _dump(list(profiles))


def parse_qos(text: str) -> list[dict[str, Any]]:
    """Profiles from a channel's ``offered_qos_profiles`` string, in either form (version 9
    names, or the enum numbers of earlier versions), returned in the version-9 form."""
    try:
        profiles = yaml.load(text, Loader=_LOADER) if text else []
    except yaml.YAMLError as err:
        raise BagError(f'offered_qos_profiles is not YAML: {err}') from None
    if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
        raise BagError(f'offered_qos_profiles is not a sequence of profiles: {text!r}')
    out = []
    for p in profiles:
        p = dict(p)
        for key, names in QOS_NAMES.items():
            if isinstance(p.get(key), int) and not isinstance(p.get(key), bool):
                p[key] = names.get(p[key], 'unknown')
        out.append(p)
    return out


# --- writing -------------------------------------------------------------------------------

@dataclass
class TopicInfo:
    name: str
    type: str
    qos: list[dict[str, Any]] = field(default_factory=list)
    count: int = 0
    channel_id: int = 0
    hash: str = ''


@dataclass
class FileInfo:
    """One file of a bag folder, for ``metadata.yaml``'s ``files``."""
    path: Path
    start_ns: int | None = None
    end_ns: int | None = None
    count: int = 0

    def metadata(self) -> dict[str, Any]:
        start = self.start_ns or 0
        return {'path': self.path.name,
                'starting_time': {'nanoseconds_since_epoch': int(start)},
                'duration': {'nanoseconds': int((self.end_ns or start) - start)},
                'message_count': self.count}


#: rosbag2_storage_mcap's ``get_minimum_split_file_size``, bytes.
MIN_SPLIT_SIZE = 1024


@dataclass
class BagWriter:
    """Writes one MCAP file, or a bag folder of split files, as rosbag2 does.

    :param path: the ``.mcap`` file, or with ``folder=True`` the bag folder to create
        (holding ``<name>_0.mcap``, ``<name>_1.mcap``... and ``metadata.yaml``).
    :param compression: ``'none'`` or ``'zstd'`` (chunk compression).
    :param chunk_size: bytes per chunk; a killed writer loses at most the open chunk.
    :param max_bag_size: with a folder, start a new file once the current one holds at
        least this many bytes (0: never; else >= `MIN_SPLIT_SIZE`), as rosbag2's
        ``max_bagfile_size``.
    :param max_bag_duration: with a folder, start a new file with the first message more
        than this many seconds after the current file's first (0: never), as rosbag2's
        ``max_bagfile_duration``.

    Each finished file ends with the Metadata record of the bag so far (as rosbag2's
    ``switch_to_next_storage`` updates it before opening the next); ``metadata.yaml``,
    written by `close`, lists every file.
    """

    path: Path
    compression: str = 'none'
    chunk_size: int = 256 * 1024
    folder: bool = False
    max_bag_size: int = 0
    max_bag_duration: float = 0.0
    topics: dict[str, TopicInfo] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.compression not in ('none', 'zstd'):
            raise BagError(f"compression must be 'none' or 'zstd', got {self.compression!r}")
        if self.max_bag_size < 0 or self.max_bag_duration < 0:
            raise BagError('max_bag_size and max_bag_duration must be >= 0 (0: no splitting)')
        if 0 < self.max_bag_size < MIN_SPLIT_SIZE:
            raise BagError(f'max_bag_size must be 0 or >= {MIN_SPLIT_SIZE} bytes, got '
                           f'{self.max_bag_size}')
        if (self.max_bag_size or self.max_bag_duration) and not self.folder:
            raise BagError('splitting (max_bag_size, max_bag_duration) writes a bag folder: '
                           'set folder')
        if self.folder:
            if self.path.exists():
                raise BagError(f'{self.path} exists already')
            self.path.mkdir(parents=True)
        elif self.path.suffix != '.mcap':
            raise BagError(f'{self.path}: a bag file must end in .mcap')
        self._splitting = bool(self.max_bag_size or self.max_bag_duration)
        self._schema_text: dict[str, tuple[str, bytes]] = {}  # type -> (encoding, data)
        self.files: list[FileInfo] = []
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.count = 0
        self._closed = False
        self._open_file()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def file_path(self) -> Path:
        """The file being written."""
        return self.files[-1].path

    def _open_file(self) -> None:
        path = self.path / f'{self.path.name}_{len(self.files)}.mcap' if self.folder \
            else self.path
        try:
            self._f: IO[bytes] = open(path, 'xb' if self.folder else 'wb')
        except OSError as err:
            raise BagError(f'cannot write {path}: {err.strerror}') from None
        self.files.append(FileInfo(path))
        self._cur = self.files[-1]
        self._w = Writer(self._f, chunk_size=self.chunk_size, compression=(
            CompressionType.ZSTD if self.compression == 'zstd' else CompressionType.NONE))
        self._w.start(profile='ros2', library='omni_msgs_util')
        self._schemas: dict[str, int] = {}
        for info in self.topics.values():  # every topic again, as rosbag2 re-creates them
            info.channel_id = self._register(info)

    def _register(self, info: TopicInfo) -> int:
        if info.type not in self._schemas:
            encoding, data = self._schema_text[info.type]
            self._schemas[info.type] = self._w.register_schema(name=info.type,
                                                               encoding=encoding, data=data)
        return self._w.register_channel(topic=info.name, message_encoding='cdr',
                                        schema_id=self._schemas[info.type],
                                        metadata={'offered_qos_profiles': qos_yaml(info.qos),
                                                  'topic_type_hash': info.hash})

    def add_topic(self, name: str, type_name: str,
                  qos: list[dict[str, Any]] | None = None,
                  definition: tuple[str, bytes] | None = None,
                  hash_string: str | None = None) -> None:
        """Register a topic: its schema (raises BagError when no definition is found) and
        channel. ``qos``: the offered profiles (default: one `qos_profile()`);
        ``definition``: the schema's (encoding, data) to write instead of the composed
        ``ros2msg`` text (`recover` keeps the bag's own); ``hash_string``: the RIHS01
        type hash instead of the installed one."""
        if name in self.topics:
            return
        pkg, short = split_type(type_name)
        full = f'{pkg}/msg/{short}'
        if full not in self._schema_text:
            self._schema_text[full] = definition if definition is not None else (
                'ros2msg', compose_schema(full).encode())
        info = TopicInfo(name, full, list(qos) if qos is not None else [qos_profile()],
                         hash=hash_string if hash_string is not None else type_hash(full))
        info.channel_id = self._register(info)
        self.topics[name] = info

    def _should_split(self, log_time_ns: int) -> bool:
        cur = self._cur
        if cur.count == 0:
            return False
        if self.max_bag_size and self._f.tell() >= self.max_bag_size:
            return True
        return bool(self.max_bag_duration) and \
            log_time_ns - cur.start_ns > self.max_bag_duration * 1e9

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; raises BagError when the disk refuses.
        (The recorder's hot path: a few microseconds, no more work than needed.)"""
        info = self.topics[topic]
        t = int(log_time_ns)
        try:
            if self._splitting and self._should_split(t):
                self._finish_file()
                self._open_file()
            self._w.add_message(channel_id=info.channel_id, log_time=t,
                                data=data if type(data) is bytes else bytes(data),
                                publish_time=t if publish_time_ns is None
                                else int(publish_time_ns), sequence=info.count)
        except OSError as err:
            raise BagError(f'cannot write {self.file_path}: {err.strerror}') from None
        info.count += 1
        self.count += 1
        self._cur.count += 1
        for span in (self, self._cur):  # the bag's and the file's time span
            if span.start_ns is None:
                span.start_ns = span.end_ns = t
            elif t < span.start_ns:
                span.start_ns = t
            elif t > span.end_ns:
                span.end_ns = t

    def flush(self) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())

    def metadata(self) -> dict[str, Any]:
        """The bag's BagMetadata map, every key of version 9 in the order of
        ``convert<BagMetadata>::encode`` (``rosbag2_storage/yaml.hpp``); each file ends
        with it bare in its MCAP record, and `close` writes it under
        ``rosbag2_bagfile_information`` into ``metadata.yaml``."""
        start = self.start_ns or 0
        duration = (self.end_ns or start) - start
        return {
            'version': 9, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': int(duration)},
            'starting_time': {'nanoseconds_since_epoch': int(start)},
            'message_count': self.count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.name, 'type': t.type, 'serialization_format':
                                    'cdr', 'offered_qos_profiles': t.qos,
                                    'type_description_hash': t.hash},
                 'message_count': t.count} for t in self.topics.values()],
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [f.path.name for f in self.files],
            'files': [f.metadata() for f in self.files],
            'custom_data': {}, 'ros_distro': 'jazzy'}

    def _finish_file(self) -> None:
        self._w.add_metadata('rosbag2', {'serialized_metadata': _dump(self.metadata())})
        self._w.finish()
        self._f.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._finish_file()
            if self.folder:
                (self.path / 'metadata.yaml').write_text(_dump(
                    {'rosbag2_bagfile_information': self.metadata()}))
        except OSError as err:
            raise BagError(f'cannot finish {self.file_path}: {err.strerror}') from None


# --- reading -------------------------------------------------------------------------------

def bag_file(path: str | Path) -> Path:
    """The .mcap file of a bag path (a file, or a bag folder)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob('*.mcap'))
        if not files:
            raise BagError(f'{path}: a folder without an .mcap file')
        return files[0]
    if not path.exists():
        raise BagError(f'{path}: no such file')
    return path


@dataclass
class BagMessage:
    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def _damaged(f: Path, why: str) -> BagError:
    return BagError(f'{f}: unreadable or truncated MCAP ({why}); '
                    f'`omni-bag recover {f} OUT.mcap` may save its complete chunks')


@contextmanager
def _mapped(f: Path, magic: bool = True) -> Iterator[tuple[mmap.mmap, int]]:
    """The file's bytes, mapped read-only, and their number; with ``magic``, only if it
    starts with the MCAP magic."""
    try:
        fh = open(f, 'rb')
    except OSError as err:
        raise BagError(f'cannot read {f}: {err.strerror}') from None
    with fh:
        if os.fstat(fh.fileno()).st_size == 0:
            raise BagError(f'{f}: not an MCAP file (empty)')
        try:
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as err:
            raise BagError(f'cannot read {f}: {err}') from None
        with mm:
            if magic and mm[:len(mcap_read.MAGIC)] != mcap_read.MAGIC:
                raise BagError(f'{f}: not an MCAP file')
            yield mm, len(mm)


def _summary(f: Path, buf: mmap.mmap, size: int) -> Summary:
    try:
        summary = mcap_read.read_summary(buf, size)
    except mcap_read.Damaged as err:
        raise _damaged(f, str(err)) from None
    if summary is None or summary.statistics is None:
        raise BagError(f'{f}: no summary (a truncated file?); try `omni-bag recover {f} '
                       'OUT.mcap`')
    return summary


def read_messages(path: str | Path, topics: Iterable[str] | None = None,
                  tolerate_truncation: bool = False) -> Iterator[BagMessage]:
    """Messages in log-time order of a complete bag, each chunk checked by its CRC (a
    damaged bag raises BagError); with ``tolerate_truncation`` those of every intact chunk
    of a file cut short or damaged (a killed writer, flipped bits), in file order."""
    f = bag_file(path)
    wanted = set(topics) if topics is not None else None
    with _mapped(f) as (buf, size):
        if tolerate_truncation:
            yield from _salvaged(buf, mcap_read.scan(buf, size), wanted)
            return
        summary = _summary(f, buf, size)
        if not summary.chunk_indexes:  # no chunks (an empty bag), or messages outside them
            yield from sorted(_salvaged(buf, mcap_read.scan(buf, size), wanted),
                              key=lambda m: m.log_time_ns)
            return
        yield from _indexed(f, buf, size, summary, wanted)


def _indexed(f: Path, buf: mmap.mmap, size: int, summary: Summary,
             wanted: set[str] | None) -> Iterator[BagMessage]:
    """The messages of the chunks the summary indexes, merged into log-time order (ties
    in file order) holding only the chunks that overlap in time."""
    schemas, channels = dict(summary.schemas), dict(summary.channels)

    def needed(ci: ChunkIndex) -> bool:
        return wanted is None or not ci.message_index_offsets or any(
            c not in channels or channels[c].topic in wanted for c in ci.message_index_offsets)

    order = sorted((ci for ci in summary.chunk_indexes if needed(ci)),
                   key=lambda ci: (ci.message_start_time, ci.chunk_start_offset))
    queue: list[tuple[int, int, int, BagMessage]] = []
    for ci in order:
        off = ci.chunk_start_offset
        while queue and queue[0][:2] < (ci.message_start_time, off):
            yield heapq.heappop(queue)[3]
        try:
            recs = mcap_read.chunk_records(mcap_read.chunk_at(buf, off, size, ci.chunk_length))
        except mcap_read.Damaged as err:
            raise BagError(f'{f}: the chunk at byte {off} is damaged ({err}); '
                           f'`omni-bag recover {f} OUT.mcap` saves the intact ones') from None
        for i, r in enumerate(recs):
            if isinstance(r, Schema):
                schemas.setdefault(r.id, r)
            elif isinstance(r, Channel):
                channels.setdefault(r.id, r)
            else:
                ch = channels.get(r.channel_id)
                if ch is None:
                    raise _damaged(f, f'a message of channel {r.channel_id} in the chunk at '
                                      f'byte {off}, and no channel record of that id')
                if wanted is not None and ch.topic not in wanted:
                    continue
                sc = schemas.get(ch.schema_id)
                heapq.heappush(queue, (r.log_time, off, i, BagMessage(
                    ch.topic, sc.name if sc else '', r.log_time, r.publish_time, r.data)))
    while queue:
        yield heapq.heappop(queue)[3]


def _salvaged(buf: mmap.mmap, found: mcap_read.Scan,
              wanted: set[str] | None) -> Iterator[BagMessage]:
    """The messages `mcap_read.scan` kept whose channel is known, in file order."""
    for m in mcap_read.scan_messages(buf, found):
        ch = found.channels.get(m.channel_id)
        if ch is None or (wanted is not None and ch.topic not in wanted):
            continue
        sc = found.schemas.get(ch.schema_id)
        yield BagMessage(ch.topic, sc.name if sc else '', m.log_time, m.publish_time, m.data)


def channel_qos(metadata: dict[str, str]) -> list[dict[str, Any]]:
    """The offered QoS profiles of an MCAP channel's metadata (version-9 form); [] when
    there are none or they do not parse (a player then offers its default)."""
    try:
        return parse_qos(metadata.get('offered_qos_profiles', ''))
    except BagError:
        return []


def bag_summary(path: str | Path) -> dict[str, Any]:
    """Topics with types and counts, start, end and duration (as ``ros2 bag info``)."""
    return bag_contents(path)[0]


def bag_contents(path: str | Path) -> tuple[dict[str, Any], dict[str, tuple[str, str]]]:
    """`bag_summary`'s figures and each schema (type name -> (encoding, text)) of a
    complete MCAP file, from one read of its summary section (checked by its CRC)."""
    f = bag_file(path)
    with _mapped(f) as (buf, size):
        summary = _summary(f, buf, size)
    st = summary.statistics
    assert st is not None
    topics = []
    for cid, ch in sorted(summary.channels.items()):
        sc = summary.schemas.get(ch.schema_id)
        topics.append({'name': ch.topic, 'type': sc.name if sc else '',
                       'count': int(st.channel_message_counts.get(cid, 0)),
                       'serialization_format': ch.message_encoding,
                       'offered_qos_profiles': channel_qos(ch.metadata)})
    figures = {'file': str(f), 'size_bytes': size, 'messages': st.message_count,
               'start_ns': st.message_start_time, 'end_ns': st.message_end_time,
               'duration_s': (st.message_end_time - st.message_start_time) * 1e-9,
               'chunks': st.chunk_count, 'topics': topics}
    schemas = {sc.name: (sc.encoding, sc.data.decode(errors='replace'))
               for sc in summary.schemas.values()}
    return figures, schemas


# --- recovery ------------------------------------------------------------------------------

@dataclass
class Recovery:
    """What `recover` saved from a bag, and what it left out and why."""

    output: Path
    #: messages written, and the intact chunks they came from
    messages: int = 0
    chunks: int = 0
    #: byte offset of each chunk left out -> why (CRC mismatch, cut short, ...)
    skipped: dict[int, str] = field(default_factory=dict)
    #: where the records stopped making sense, and where reading resumed
    damage: list[str] = field(default_factory=list)
    #: messages left out because no intact record describes their channel or its schema
    unknown: int = 0
    #: the summary section: 'intact', 'absent', or why it was not used
    summary: str = ''

    def report(self, most: int = 10) -> str:
        """What the CLI prints: one line of what was saved, then one per kind of loss."""
        def listed(items: list[str]) -> str:
            more = f'; and {len(items) - most} more' if len(items) > most else ''
            return '; '.join(items[:most]) + more

        lines = [f'{self.messages} messages of {self.chunks} intact chunks saved to '
                 f'{self.output}']
        if self.skipped:
            n = len(self.skipped)
            lines.append(f"{n} chunk{'s' if n > 1 else ''} skipped: " + listed(
                [f'byte {o}: {why}' for o, why in sorted(self.skipped.items())]))
        if self.damage:
            lines.append(f'damage: {listed(self.damage)}')
        if self.unknown:
            lines.append(f'{self.unknown} messages skipped: no intact record describes '
                         'their channel or its schema')
        lines.append(f'summary section: {self.summary}')
        return '\n'.join(lines)


def recover(src: str | Path, dst: str | Path) -> Recovery:
    """Write every message of every intact chunk of a bag that is cut short or damaged
    anywhere into a complete bag ``dst``, in file order, each topic with its recorded
    schema, type hash and offered QoS (`mcap_read.scan` says how chunks are found and
    checked). Raises BagError when nothing can be saved; what was left out and why is in
    the returned `Recovery`."""
    if Path(src).is_dir() and len(list(Path(src).glob('*.mcap'))) > 1:
        files = sorted(Path(src).glob('*.mcap'), key=lambda f: (len(f.name), f.name))
        raise BagError(f'{src}: a bag split into {len(files)} files; recover one of them (a '
                       f'killed recorder leaves the last, {files[-1]}, cut short)')
    src, dst = bag_file(src), Path(dst)
    if dst.exists() and dst.resolve() == src.resolve():
        raise BagError(f'{dst}: recovering a bag onto itself would destroy it')
    with _mapped(src, magic=False) as (buf, size):
        found = mcap_read.scan(buf, size)
        if not found.magic and not found.chunks:
            raise BagError(f'{src}: not an MCAP file (no MCAP magic, no intact chunk)')
        out = Recovery(dst, chunks=found.chunks, skipped=dict(found.skipped),
                       damage=list(found.damage), summary=found.summary)
        writer: BagWriter | None = None
        topics: dict[int, str | None] = {}  # channel id -> topic written, None: left out
        try:
            for m in mcap_read.scan_messages(buf, found):
                if writer is None:
                    writer = BagWriter(dst)
                if m.channel_id not in topics:
                    topics[m.channel_id] = _recovered_topic(writer, found, m.channel_id)
                topic = topics[m.channel_id]
                if topic is None:
                    out.unknown += 1
                    continue
                writer.write(topic, m.data, m.log_time, m.publish_time)
                out.messages += 1
        finally:
            if writer is not None:
                writer.close()
    if not out.messages:
        if writer is not None:
            writer.file_path.unlink()
        raise BagError(f'{src}: no message to recover; ' +
                       out.report().split('\n', 1)[-1].replace('\n', '; '))
    return out


def _recovered_topic(writer: BagWriter, found: mcap_read.Scan, cid: int) -> str | None:
    """Register a channel's topic as the bag recorded it; None if it cannot be."""
    ch = found.channels.get(cid)
    sc = found.schemas.get(ch.schema_id) if ch is not None else None
    if ch is None or sc is None:
        return None
    try:
        qos = parse_qos(ch.metadata.get('offered_qos_profiles', ''))
    except BagError:
        qos = []
    try:
        writer.add_topic(ch.topic, sc.name, qos or None,
                         definition=(sc.encoding, sc.data) if sc.data else None,
                         hash_string=ch.metadata.get('topic_type_hash'))
    except BagError:
        return None
    return ch.topic
