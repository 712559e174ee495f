"""Bags as ``ros2 bag record`` leaves them, for reading (ROS-free).

A bag is a folder with ``metadata.yaml`` (``rosbag2_bagfile_information``) and the files
it lists in ``relative_file_paths`` (split files, read in that order), or a folder of
``.mcap`` / ``.db3`` files without metadata, or one bare file. Storage: MCAP (``mcap``)
or sqlite3 (``.db3``, the default before Iron). Compression: zstd chunks inside MCAP,
zstd files (``compression_mode: file``, files ending ``.zstd``) or zstd messages
(``compression_mode: message``). Of the metadata only what every version from 3 on holds
is used (``storage_identifier``, ``relative_file_paths``, ``compression_format``,
``compression_mode``), so versions 5 to 9 read alike.

Topics recorded under a namespace (``/robot1/odom``) are presented without it when the
namespace is given (``/odom``). Message definitions come from the bag (MCAP schemas, the
sqlite3 ``message_definitions`` table) or else from the installed ``.msg`` files; a type
with neither is listed, and its messages are left to the caller to skip.
"""

from __future__ import annotations

import heapq
import re
import sqlite3
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from . import bag
from .bag import BagError, BagMessage


@dataclass
class RecordedTopic:
    name: str
    type: str
    count: int = 0
    serialization_format: str = 'cdr'
    #: the offered QoS profiles recorded with the topic (version-9 form, `bag.parse_qos`)
    qos: list[dict[str, Any]] = field(default_factory=list)


def _split_index(p: Path) -> tuple[int, str]:
    m = re.search(r'_(\d+)\.(?:mcap|db3)(?:\.zstd)?$', p.name)
    return (int(m.group(1)) if m else -1, p.name)


class RecordedBag:
    """One bag, whatever its form; see the module docstring.

    :param path: a bag folder or a ``.mcap`` / ``.db3`` file.
    :param namespace: e.g. ``/robot1``: topics under it are named without it.
    """

    def __init__(self, path: str | Path, namespace: str = '') -> None:
        self.path = Path(path)
        self.namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
        self._tmp: tempfile.TemporaryDirectory | None = None
        self.compression_mode = ''
        self.version: int | None = None
        if not self.path.exists():
            raise BagError(f'{self.path}: no such file or folder')
        if self.path.is_dir():
            self.files = self._folder_files()
        else:
            self.files = [self.path]
        self.storage = 'sqlite3' if self.files[0].name.endswith(('.db3', '.db3.zstd')) \
            else 'mcap'
        if self.compression_mode == 'file' or any(f.suffix == '.zstd' for f in self.files):
            self.files = [self._decompressed(f) for f in self.files]
        self.topics: dict[str, RecordedTopic] = {}
        self._schemas: dict[str, tuple[str, str]] = {}  # type -> (encoding, text)
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.count = 0
        self.chunks = 0
        self._file_topics: dict[Path, set[str]] = {}  # MCAP: each file's recorded names
        for f in self.files:
            self._scan(f)

    # --- where the files are ---------------------------------------------------------

    def _folder_files(self) -> list[Path]:
        meta_file = self.path / 'metadata.yaml'
        if meta_file.is_file():
            try:
                meta = yaml.safe_load(meta_file.read_text())['rosbag2_bagfile_information']
                rel = [str(p) for p in meta['relative_file_paths']]
            except (yaml.YAMLError, KeyError, TypeError) as err:
                raise BagError(f'{meta_file}: not rosbag2 metadata ({err})') from None
            self.version = meta.get('version')
            self.compression_mode = str(meta.get('compression_mode') or '').lower()
            if meta.get('compression_format') not in (None, '', 'zstd'):
                raise BagError(f"{meta_file}: compression {meta['compression_format']!r} is "
                               'not supported (only zstd)')
            # before version 4 the paths start with the folder's name
            base = self.path.parent if (self.version or 9) < 4 else self.path
            files = [Path(p) if Path(p).is_absolute() else base / p for p in rel]
            missing = [str(f) for f in files if not f.is_file()]
            if missing:
                raise BagError(f'{meta_file} lists files that are not there: {missing}')
            if not files:
                raise BagError(f'{meta_file} lists no files')
            return files
        files = sorted((p for p in self.path.iterdir()
                        if p.name.endswith(('.mcap', '.db3', '.mcap.zstd', '.db3.zstd'))),
                       key=_split_index)
        if not files:
            raise BagError(f'{self.path}: a folder without metadata.yaml, .mcap or .db3 files')
        return files

    def _decompressed(self, f: Path) -> Path:
        if f.suffix != '.zstd':
            return f
        import zstandard
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix='omni-bag-')
        out = Path(self._tmp.name) / f.name[:-len('.zstd')]
        try:
            with open(f, 'rb') as src, open(out, 'wb') as dst:
                zstandard.ZstdDecompressor().copy_stream(src, dst)
        except zstandard.ZstdError as err:
            raise BagError(f'{f}: not a zstd file ({err})') from None
        return out

    # --- what is in them -------------------------------------------------------------

    def topic_name(self, recorded: str) -> str:
        """The name a recorded topic goes by (its namespace stripped)."""
        ns = self.namespace
        if ns and recorded.startswith(ns + '/'):
            return recorded[len(ns):]
        return recorded

    def _add(self, name: str, type_name: str, count: int, fmt: str,
             start: int | None, end: int | None,
             qos: list[dict[str, Any]] | None = None) -> None:
        name = self.topic_name(name)
        t = self.topics.setdefault(name, RecordedTopic(name, type_name, 0, fmt))
        if qos and not t.qos:
            t.qos = qos
        t.count += count
        self.count += count
        if start is not None and count:
            self.start_ns = start if self.start_ns is None else min(self.start_ns, start)
            self.end_ns = end if self.end_ns is None else max(self.end_ns, end)

    def _scan(self, f: Path) -> None:
        if self.storage == 'mcap':
            s, schemas = bag.bag_contents(f)
            self._file_topics[f] = {t['name'] for t in s['topics']}
            for t in s['topics']:
                self._add(t['name'], t['type'], t['count'], t['serialization_format'],
                          s['start_ns'], s['end_ns'], t['offered_qos_profiles'])
            self.chunks += s['chunks']
            for name, enc_text in schemas.items():
                self._schemas.setdefault(name, enc_text)
            return
        with closing(self._sqlite(f)) as con:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE "
                                                "type = 'table'")}
            if not {'topics', 'messages'} <= tables:
                raise BagError(f'{f}: not a rosbag2 sqlite3 file (no topics/messages tables)')
            stats = {r[0]: r[1:] for r in con.execute(
                'SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages '
                'GROUP BY topic_id')}
            columns = {r[1] for r in con.execute('PRAGMA table_info(topics)')}
            qos_column = 'offered_qos_profiles' if 'offered_qos_profiles' in columns \
                else "''"
            for tid, name, type_name, fmt, qos_text in con.execute(
                    f'SELECT id, name, type, serialization_format, {qos_column} FROM topics '
                    'ORDER BY id'):
                n, lo, hi = stats.get(tid, (0, None, None))
                try:
                    qos = bag.parse_qos(qos_text or '')
                except BagError:
                    qos = []
                self._add(name, type_name, n, fmt, lo, hi, qos)
            if 'message_definitions' in tables:
                for type_name, enc, text in con.execute(
                        'SELECT topic_type, encoding, encoded_message_definition '
                        'FROM message_definitions'):
                    if text:
                        self._schemas.setdefault(type_name, (enc, text))

    @staticmethod
    def _sqlite(f: Path) -> sqlite3.Connection:
        try:
            con = sqlite3.connect(f'{f.resolve().as_uri()}?mode=ro', uri=True)
            con.execute('SELECT name FROM sqlite_master LIMIT 1')
        except sqlite3.DatabaseError as err:
            raise BagError(f'{f}: not a sqlite3 bag ({err})') from None
        return con

    def schema(self, type_name: str) -> tuple[str, str] | None:
        """(encoding, text) of a type: from the bag if it holds a ``ros2msg`` definition,
        else composed from the installed ``.msg`` files; None if neither has one."""
        got = self._schemas.get(type_name)
        if got and got[0] == 'ros2msg' and got[1].strip():
            return got
        try:
            return 'ros2msg', bag.compose_schema(type_name)
        except BagError:
            return None

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order across the files, topics named as `topic_name`."""
        wanted = set(topics) if topics is not None else None
        streams = [self._file_messages(f, wanted) for f in self.files]
        yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def _file_messages(self, f: Path, wanted: set[str] | None) -> Iterator[BagMessage]:
        unzip = None
        if self.compression_mode == 'message':
            import zstandard
            unzip = zstandard.ZstdDecompressor()
        if self.storage == 'mcap':
            recorded = None if wanted is None else [
                t for t in self._file_topics[f] if self.topic_name(t) in wanted]
            for m in bag.read_messages(f, recorded):
                yield BagMessage(self.topic_name(m.topic), m.type, m.log_time_ns,
                                 m.publish_time_ns, unzip.decompress(m.data) if unzip
                                 else m.data)
            return
        with closing(self._sqlite(f)) as con:
            names = {tid: (self.topic_name(n), t) for tid, n, t in con.execute(
                'SELECT id, name, type FROM topics')}
            for tid, stamp, data in con.execute(
                    'SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id'):
                name, type_name = names[tid]
                if wanted is None or name in wanted:
                    data = bytes(data)
                    yield BagMessage(name, type_name, stamp, stamp,
                                     unzip.decompress(data) if unzip else data)

    def summary(self) -> dict[str, Any]:
        """As `bag.bag_summary`, over all files, with the storage and the files."""
        start = self.start_ns or 0
        end = self.end_ns or start
        return {'file': str(self.path), 'files': [str(f) for f in self.files],
                'storage': self.storage, 'version': self.version,
                'size_bytes': sum(f.stat().st_size for f in self.files),
                'messages': self.count, 'start_ns': start, 'end_ns': end,
                'duration_s': (end - start) * 1e-9,
                'chunks': self.chunks if self.storage == 'mcap' else None,
                'topics': [{'name': t.name, 'type': t.type, 'count': t.count,
                            'serialization_format': t.serialization_format}
                           for t in self.topics.values()]}

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> RecordedBag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
