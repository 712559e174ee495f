"""Bounds-checked reading of MCAP files, whole or damaged (ROS-free).

An MCAP file is the magic ``\\x89MCAP0\\r\\n``, then records (opcode u8, content length
u64 little-endian, content), the last of them a Footer, then the magic again. Messages
sit in Chunk records (opcode 0x06) with the CRC32 of their uncompressed records; the
summary section after the Data End record repeats the schemas and channels and indexes
the chunks, and the Footer holds the CRC32 of the summary. Everything here reads from a
buffer (bytes or an mmap) with every length checked against what is there, so damaged
bytes give `Damaged` (naming what is wrong), never a read past the end or an
allocation as large as a flipped length field:

* `read_summary`: the footer and the summary section, checked by the summary CRC;
* `chunk_records`: one chunk, checked by its CRC (and its size), its records parsed;
* `scan`: a walk over a damaged file's records that keeps every intact chunk and,
  after a record that makes no sense, resynchronises at the next chunk whose CRC
  checks (`Scan`; what `bag.recover` writes out).

The record layouts are those of the MCAP specification (and of the ``mcap`` package's
``records`` module, whose record classes are returned).
"""

from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass, field

from mcap.records import Channel, ChunkIndex, Message, Schema, Statistics
from mcap.summary import Summary

MAGIC = b'\x89MCAP0\r\n'
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = range(1, 9)
ATTACHMENT, ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX = range(9, 14)
SUMMARY_OFFSET, DATA_END = 14, 15
NAMES = {HEADER: 'header', FOOTER: 'footer', SCHEMA: 'schema', CHANNEL: 'channel',
         MESSAGE: 'message', CHUNK: 'chunk', MESSAGE_INDEX: 'message index',
         CHUNK_INDEX: 'chunk index', ATTACHMENT: 'attachment',
         ATTACHMENT_INDEX: 'attachment index', STATISTICS: 'statistics',
         METADATA: 'metadata', METADATA_INDEX: 'metadata index',
         SUMMARY_OFFSET: 'summary offset', DATA_END: 'data end'}
FOOTER_SIZE = 1 + 8 + 20  # opcode, length, summary start, summary offset start, summary CRC
#: The most a chunk may claim to hold uncompressed (a damaged size must not be allocated).
MAX_UNCOMPRESSED = 1 << 31

_OPLEN = struct.Struct('<BQ')
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_MESSAGE = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct('<QQQI')    # start time, end time, uncompressed size, CRC
_STATS = struct.Struct('<QHIIIIQQ')
_INDEX = struct.Struct('<QQQQ')    # start time, end time, chunk offset, chunk length
_ID_COUNT = struct.Struct('<HQ')   # channel id and a count or an offset
_INDEX_ENTRY = struct.Struct('<QQ')  # a message index's log time and offset

Buffer = bytes | bytearray | mmap.mmap


class Damaged(ValueError):
    """Bytes that are not the MCAP record they should be; the message says what."""


def a_record(op: int, adjective: str = '') -> str:
    """'a chunk record', 'a damaged metadata record', 'an attachment record', 'a record of
    opcode 0x86'."""
    words = ' '.join(w for w in (adjective, NAMES[op] if op in NAMES else '', 'record') if w)
    article = 'an' if words[0] in 'aeiou' else 'a'
    return f'{article} {words}' + ('' if op in NAMES else f' of opcode 0x{op:02x}')


class _Cursor:
    """Reads one record's fields, never past ``end``."""

    __slots__ = ('buf', 'pos', 'end')

    def __init__(self, buf: Buffer, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def take(self, n: int) -> bytes:
        if n > self.end - self.pos:
            raise Damaged(f'a field of {n} bytes runs past its record')
        b = bytes(self.buf[self.pos:self.pos + n])
        self.pos += n
        return b

    def unpack(self, st: struct.Struct) -> tuple:
        if st.size > self.end - self.pos:
            raise Damaged('a field runs past its record')
        v = st.unpack_from(self.buf, self.pos)
        self.pos += st.size
        return v

    def u16(self) -> int:
        return self.unpack(_U16)[0]

    def u32(self) -> int:
        return self.unpack(_U32)[0]

    def u64(self) -> int:
        return self.unpack(_U64)[0]

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode()
        except UnicodeDecodeError:
            raise Damaged('a string that is not UTF-8') from None

    def strings(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > self.end:
            raise Damaged('a map runs past its record')
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        if self.pos != end:
            raise Damaged('a map runs past its length')
        return out

    def pairs(self, st: struct.Struct) -> dict[int, int]:
        n = self.u32()
        if n % st.size or n > self.end - self.pos:
            raise Damaged('an array of the wrong length')
        out = dict(st.iter_unpack(bytes(self.buf[self.pos:self.pos + n])))
        self.pos += n
        return out

    def done(self) -> None:
        if self.pos != self.end:
            raise Damaged(f'{self.end - self.pos} bytes left over in its record')


def _schema(c: _Cursor) -> Schema:
    sid = c.u16()
    name, encoding = c.string(), c.string()
    return Schema(id=sid, name=name, encoding=encoding, data=c.take(c.u32()))


def _channel(c: _Cursor) -> Channel:
    cid, sid = c.u16(), c.u16()
    topic, encoding = c.string(), c.string()
    return Channel(id=cid, schema_id=sid, topic=topic, message_encoding=encoding,
                   metadata=c.strings())


def _message(buf: Buffer, pos: int, end: int) -> Message:
    if end - pos < _MESSAGE.size:
        raise Damaged('a message record shorter than its fields')
    cid, seq, log, pub = _MESSAGE.unpack_from(buf, pos)
    return Message(channel_id=cid, sequence=seq, log_time=log, publish_time=pub,
                   data=bytes(buf[pos + _MESSAGE.size:end]))


def _check_layout(op: int, c: _Cursor) -> None:
    """Parse the fields of a record that is read only to be passed over."""
    if op == HEADER:
        c.string()
        c.string()
    elif op == MESSAGE_INDEX:
        c.u16()
        c.pairs(_INDEX_ENTRY)
    elif op == METADATA:
        c.string()
        c.strings()
    elif op == ATTACHMENT:
        c.u64()
        c.u64()
        c.string()
        c.string()
        c.take(c.u64())
        c.u32()
    elif op == DATA_END:
        c.u32()
    c.done()


def records(raw: Buffer) -> list[Schema | Channel | Message]:
    """The schema, channel and message records of a chunk's uncompressed content, which
    they must fill exactly (other records, which chunks do not hold, are damage)."""
    out: list[Schema | Channel | Message] = []
    p, n = 0, len(raw)
    while p < n:
        if n - p < 9:
            raise Damaged('its records end inside a record header')
        op, length = _OPLEN.unpack_from(raw, p)
        q = p + 9
        e = q + length
        if e > n:
            raise Damaged(f'{a_record(op)} inside it runs past its end')
        if op == MESSAGE:
            out.append(_message(raw, q, e))
        elif op in (SCHEMA, CHANNEL):
            c = _Cursor(raw, q, e)
            out.append(_schema(c) if op == SCHEMA else _channel(c))
            c.done()
        elif op < 0x80:  # 0x80 and up: private records, which a reader passes over
            raise Damaged(f'it holds {a_record(op)}')
        p = e
    return out


@dataclass
class ChunkHead:
    """A chunk record's fields; ``data`` is the (compressed) records."""
    start: int
    end: int
    uncompressed_size: int
    crc: int
    compression: str
    data: bytes


def chunk_head(buf: Buffer, pos: int, end: int) -> ChunkHead:
    """The fields of the chunk record whose content spans ``buf[pos:end]``; the content
    must be exactly its fields (`Damaged` otherwise)."""
    c = _Cursor(buf, pos, end)
    start, stop, usize, crc = c.unpack(_CHUNK)
    n = c.u32()
    if n > 16:
        raise Damaged(f'a compression name of {n} bytes')
    compression = c.take(n).decode(errors='replace')
    if c.u64() != c.end - c.pos:
        raise Damaged('its data length does not match the record length')
    return ChunkHead(start, stop, usize, crc, compression, c.take(c.end - c.pos))


def _uncompress(head: ChunkHead) -> bytes:
    if head.uncompressed_size > MAX_UNCOMPRESSED:
        raise Damaged(f'it claims {head.uncompressed_size} bytes uncompressed')
    if head.compression == '':
        return head.data
    if head.compression == 'zstd':
        import zstandard
        try:
            size = zstandard.get_frame_parameters(head.data).content_size
            if size not in (head.uncompressed_size, zstandard.CONTENTSIZE_UNKNOWN):
                raise Damaged(f'its zstd frame holds {size} bytes, its record says '
                              f'{head.uncompressed_size}')
            return zstandard.ZstdDecompressor().decompress(
                head.data, max_output_size=head.uncompressed_size)
        except zstandard.ZstdError as err:
            raise Damaged(f'zstd cannot decompress it: {err}') from None
    if head.compression == 'lz4':  # which rosbag2 writes only when configured to
        raise Damaged('its compression is lz4, which is not read here (only zstd and none)')
    raise Damaged(f'unknown compression {head.compression!r}')


def chunk_records(head: ChunkHead) -> list[Schema | Channel | Message]:
    """A chunk's records, checked: decompressed, its size and (if it has one) its CRC
    as recorded, its records parsed (`Damaged` says which check failed)."""
    raw = _uncompress(head)
    if len(raw) != head.uncompressed_size:
        raise Damaged(f'it holds {len(raw)} bytes, its record says {head.uncompressed_size}')
    if head.crc and zlib.crc32(raw) != head.crc:
        raise Damaged('CRC mismatch')
    return records(raw)


def chunk_at(buf: Buffer, pos: int, size: int, length: int | None = None) -> ChunkHead:
    """The chunk record at byte ``pos`` (of ``length`` bytes, when an index says so)."""
    if pos < 0 or size - pos < 9:
        raise Damaged(f'no record at byte {pos} of a {size}-byte file')
    op, n = _OPLEN.unpack_from(buf, pos)
    if op != CHUNK:
        raise Damaged(f'{a_record(op)} where a chunk should be')
    if length is not None and n + 9 != length:
        raise Damaged(f'a chunk of {n + 9} bytes where the index says {length}')
    if pos + 9 + n > size:
        raise Damaged('the chunk runs past the end of the file')
    return chunk_head(buf, pos + 9, pos + 9 + n)


# --- the summary ---------------------------------------------------------------------------

def read_summary(buf: Buffer, size: int) -> Summary | None:
    """The summary section of a whole file (None if it has none), found by the footer and
    checked by the footer's summary CRC when the writer wrote one."""
    if size < 2 * len(MAGIC) + FOOTER_SIZE:
        raise Damaged(f'{size} bytes, too short for an MCAP header and footer: cut short?')
    foot = size - len(MAGIC) - FOOTER_SIZE
    if buf[size - len(MAGIC):size] != MAGIC:
        raise Damaged('it does not end with the MCAP magic: cut short?')
    op, n = _OPLEN.unpack_from(buf, foot)
    if op != FOOTER or n != 20:
        raise Damaged('no footer record before the closing magic')
    start, _offsets, crc = struct.unpack_from('<QQI', buf, foot + 9)
    if start == 0:
        return None
    if not len(MAGIC) <= start <= foot:
        raise Damaged(f'the footer puts the summary at byte {start}, outside the file')
    if crc and zlib.crc32(buf[start:size - len(MAGIC) - 4]) != crc:
        raise Damaged('summary section CRC mismatch')
    summary = Summary()
    p = start
    while p < foot:
        if foot - p < 9:
            raise Damaged(f'byte {p}: the summary ends inside a record header')
        op, n = _OPLEN.unpack_from(buf, p)
        if n > foot - p - 9:
            raise Damaged(f'byte {p}: {a_record(op)} runs past the summary')
        c = _Cursor(buf, p + 9, p + 9 + n)
        try:
            if op == SCHEMA:
                s = _schema(c)
                summary.schemas[s.id] = s
            elif op == CHANNEL:
                ch = _channel(c)
                summary.channels[ch.id] = ch
            elif op == STATISTICS:
                f = c.unpack(_STATS)
                summary.statistics = Statistics(
                    message_count=f[0], schema_count=f[1], channel_count=f[2],
                    attachment_count=f[3], metadata_count=f[4], chunk_count=f[5],
                    message_start_time=f[6], message_end_time=f[7],
                    channel_message_counts=c.pairs(_ID_COUNT))
            elif op == CHUNK_INDEX:
                t0, t1, off, length = c.unpack(_INDEX)
                offsets = c.pairs(_ID_COUNT)
                index_length = c.u64()
                compression = c.string()
                summary.chunk_indexes.append(ChunkIndex(
                    message_start_time=t0, message_end_time=t1, chunk_start_offset=off,
                    chunk_length=length, message_index_offsets=offsets,
                    message_index_length=index_length, compression=compression,
                    compressed_size=c.u64(), uncompressed_size=c.u64()))
            else:  # attachment, metadata and summary-offset indexes: not needed here
                c.pos = c.end
            c.done()
        except Damaged as err:
            raise Damaged(f'byte {p}: {a_record(op)} of the summary: {err}') from None
        p += 9 + n
    return summary


# --- a damaged file ------------------------------------------------------------------------

@dataclass
class Scan:
    """What `scan` found in a (damaged) file."""
    #: (start, end) byte spans of the intact chunks (or, in a file without chunks, of
    #: the message records), in file order (`scan_messages` reads them again).
    spans: list[tuple[int, int]] = field(default_factory=list)
    chunks: int = 0
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    #: byte offset of each chunk left out -> why
    skipped: dict[int, str] = field(default_factory=dict)
    #: where the records stopped making sense, and where reading resumed
    damage: list[str] = field(default_factory=list)
    #: 'intact', 'absent', or why the summary section was not used
    summary: str = ''
    magic: bool = True


def _intact_chunk(buf: Buffer, pos: int, size: int
                  ) -> tuple[ChunkHead, list[Schema | Channel | Message]]:
    head = chunk_at(buf, pos, size)
    return head, chunk_records(head)


def _next_chunk(buf: Buffer, start: int, size: int, found: Scan) -> int | None:
    """The offset of the first chunk at or after ``start`` whose CRC is there and checks;
    chunk records on the way that are sound but do not check are noted as skipped."""
    p = start
    while True:
        q = buf.find(b'\x06', p)
        if q < 0 or size - q < 9 + _CHUNK.size:
            return None
        p = q + 1
        (n,) = _U64.unpack_from(buf, q + 1)
        if n > size - q - 9:
            continue
        try:
            head = chunk_head(buf, q + 9, q + 9 + n)
        except Damaged:
            continue  # not a chunk record: chance bytes
        if head.crc == 0:
            continue  # without its CRC a chunk cannot be told from chance bytes
        try:
            chunk_records(head)
        except Damaged as err:
            found.skipped.setdefault(q, str(err))
            continue
        return q


def scan(buf: Buffer, size: int) -> Scan:
    """Walk the records of a file that may be cut short or damaged anywhere.

    Chunks are kept when their CRC checks (or, without a CRC, when their size and records
    are sound), and left out (`Scan.skipped`) when not. After a record that does not
    parse, or runs past the end of the file, the walk resynchronises at the first chunk
    after the last one kept whose CRC checks. Every step advances: the walk's position
    within a stretch, and the last kept chunk between stretches. Schemas and channels come
    from the kept chunks and from the summary section if its CRC checks."""
    found = Scan(magic=buf[:len(MAGIC)] == MAGIC)
    try:
        summary = read_summary(buf, size)
        found.summary = 'absent' if summary is None else 'intact'
        if summary is not None:
            found.schemas.update(summary.schemas)
            found.channels.update(summary.channels)
    except Damaged as err:
        found.summary = f'not used: {err}'
    anchor = len(MAGIC) if found.magic else 0  # the end of the last record known sound
    spans: dict[int, int] = {}
    pos = anchor
    while pos < size:
        why = None
        end = size
        if size - pos < 9:
            why = 'the file ends inside a record header'
        else:
            op, n = _OPLEN.unpack_from(buf, pos)
            end = pos + 9 + n
            if n > size - pos - 9:
                why = f'{a_record(op)} of {n} bytes runs past the end of the file'
                if op == CHUNK:
                    found.skipped.setdefault(pos, 'it runs past the end of the file')
            elif op == CHUNK:
                try:
                    head = chunk_head(buf, pos + 9, end)
                except Damaged as err:
                    why = f'a damaged chunk record ({err})'
                    found.skipped.setdefault(pos, f'its header is damaged ({err})')
                else:
                    try:
                        recs = chunk_records(head)
                    except Damaged as err:  # sound framing: go on after it
                        found.skipped.setdefault(pos, str(err))
                    else:
                        for r in recs:
                            if isinstance(r, Schema):
                                found.schemas.setdefault(r.id, r)
                            elif isinstance(r, Channel):
                                found.channels.setdefault(r.id, r)
                        if pos not in spans:
                            found.chunks += 1
                        spans[pos] = end
                        anchor = end
            elif op == DATA_END and n == 4:
                break  # the summary section follows (read above, by the footer)
            elif op in (SCHEMA, CHANNEL):
                c = _Cursor(buf, pos + 9, end)
                try:
                    r = _schema(c) if op == SCHEMA else _channel(c)
                    c.done()
                except Damaged as err:
                    why = f'{a_record(op, "damaged")} ({err})'
                else:
                    (found.schemas if op == SCHEMA else found.channels).setdefault(r.id, r)
            elif op == MESSAGE:
                if n < _MESSAGE.size:
                    why = 'a message record shorter than its fields'
                else:
                    spans[pos] = end
            elif op in (MESSAGE_INDEX, METADATA, ATTACHMENT) or (op == HEADER and
                                                                pos == len(MAGIC)):
                try:
                    _check_layout(op, _Cursor(buf, pos + 9, end))
                except Damaged as err:
                    why = f'{a_record(op, "damaged")} ({err})'
            else:
                why = f'{a_record(op)} where none belongs'
        if why is None:
            pos = end
            continue
        nxt = _next_chunk(buf, anchor, size, found)
        found.damage.append(f'byte {pos}: {why}, ' + (
            f'resumed at the chunk at byte {nxt}' if nxt is not None
            else 'and no intact chunk after it'))
        if nxt is None:
            break
        pos = nxt
    if found.chunks:  # a chunked file holds no messages outside chunks: such a record
        # is damage (a message index with a flipped opcode bit reads as a message)
        loose = [off for off in spans if buf[off] == MESSAGE]
        for off in loose:
            del spans[off]
        if loose:
            found.damage.append(f'{len(loose)} message records outside the chunks of a '
                                f'chunked file left out (the first at byte {loose[0]})')
    found.spans = sorted(spans.items())
    return found


def scan_messages(buf: Buffer, found: Scan):
    """The messages of the spans `scan` kept, in file order."""
    for start, end in found.spans:
        if buf[start] == MESSAGE:
            yield _message(buf, start + 9, end)
            continue
        for r in chunk_records(chunk_head(buf, start + 9, end)):
            if isinstance(r, Message):
                yield r
