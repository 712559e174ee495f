"""A reader that applies the decode rules of rosbag2 (Jazzy) and yaml-cpp (0.8) to a bag's
metadata, written from their C++ source so that the tests can find, without ``ros2 bag``,
what would make ``ros2 bag info`` or ``ros2 bag play`` throw.

The rules, each from the file that holds it:

* ``rosbag2_storage/src/rosbag2_storage/metadata_io.cpp``: ``metadata.yaml`` holds the
  bag's metadata under ``rosbag2_bagfile_information`` (`read_metadata_yaml`);
* ``rosbag2_storage_mcap/src/mcap_storage.cpp`` (``read_metadata``): every Metadata
  record named ``rosbag2`` with a non-empty ``serialized_metadata`` is decoded as the bare
  BagMetadata map (no wrapper); without one the version is taken as 8; the Statistics
  record must be there; every channel needs its schema; a channel's
  ``offered_qos_profiles`` is decoded with the record's version (`read_mcap_metadata`);
* ``rosbag2_storage/include/rosbag2_storage/yaml.hpp`` (``convert<BagMetadata>``,
  ``convert<TopicMetadata>``, ``convert<FileInformation>`` ...): the keys required per
  version: always ``version``, ``storage_identifier``, ``duration.nanoseconds``,
  ``starting_time.nanoseconds_since_epoch``, ``message_count``,
  ``topics_with_message_count`` (a sequence), ``relative_file_paths`` (a sequence);
  from 3 ``compression_format`` and ``compression_mode``; from 5 ``files``; from 6
  ``custom_data``; from 7 each topic's ``type_description_hash``; from 8 ``ros_distro``;
  ``offered_qos_profiles`` from 4 to 8 a string (YAML of a sequence), from 9 a sequence
  (``decode_for_version``, which throws on an undefined node or a failed conversion);
* ``rosbag2_storage/src/rosbag2_storage/qos.cpp`` (``convert<rclcpp::QoS>``): a profile
  whose ``history`` reads as an integer 0-3 is the old form (policies as integers),
  otherwise every policy is read as a string through rmw's ``*_from_str``; ``depth`` is
  read only for ``keep_last``; ``deadline``, ``lifespan`` and
  ``liveliness_lease_duration`` need ``sec`` and ``nsec`` (uint64);
  ``avoid_ros_namespace_conventions`` a bool;
* yaml-cpp 0.8 (``include/yaml-cpp/node/impl.h``, ``convert.h``, ``src/convert.cpp``):
  ``operator[]`` on a scalar throws (BadSubscript); ``as<T>()`` on a missing key throws
  (InvalidNode); ``as<std::string>()`` takes any scalar and gives ``"null"`` for a null,
  throws on a map or sequence; numbers are read by ``istream`` with the base from the
  prefix (``0x``, ``0``), no ``-`` for unsigned types, nothing but spaces after; bools are
  y/yes/true/on and n/no/false/off in lower, upper or capitalised case;
  ``std::vector`` needs a sequence;
* ``rosbag2_cpp/src/rosbag2_cpp/readers/sequential_reader.cpp``: the files of
  ``relative_file_paths`` lie in the bag folder (from version 4) and are opened one by one;
* rmw (``rmw/src/qos_string_conversions.c``): ``*_from_str`` knows the names listed in
  `POLICY_NAMES`; any other name becomes the policy's UNKNOWN value. rosbag2 does not
  throw there, but a profile with an UNKNOWN policy is not what was recorded, so with
  ``strict=True`` (the default) such a name is an error, except ``unknown`` itself, which
  rosbag2's encoder writes for an UNKNOWN policy (``history: unknown`` is common: the
  graph does not report history).

And, for the writing side, `full_text`: the schema text as
``rosbag2_cpp/src/rosbag2_cpp/message_definitions/local_message_definition_source.cpp``
(``get_full_text``) composes it, with its regular expression for field types.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader

POLICY_NAMES = {
    'history': ('system_default', 'keep_last', 'keep_all'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_topic', 'best_available'),
}
NULL_TAG = 'tag:yaml.org,2002:null'


class Rosbag2Error(Exception):
    """Where rosbag2 or yaml-cpp would throw (or, strict, read a policy as UNKNOWN)."""


@dataclass
class _Missing:
    """yaml-cpp's zombie node: what ``operator[]`` returns for a key that is not there."""
    path: str


# --- yaml-cpp's node rules -------------------------------------------------------------------

def _fail(path: str, why: str) -> Rosbag2Error:
    return Rosbag2Error(f'{path or "<root>"}: {why}')


def _is_null(n: Any) -> bool:
    return isinstance(n, yaml.ScalarNode) and n.tag == NULL_TAG


def _get(n: Any, key: str, path: str) -> Any:
    """``node[key]`` on a const node."""
    sub = f'{path}.{key}' if path else key
    if isinstance(n, _Missing):
        raise _fail(n.path, 'missing (InvalidNode)')
    if isinstance(n, yaml.ScalarNode) and not _is_null(n):
        raise _fail(path, f'a scalar where a map with {key!r} is required (BadSubscript)')
    if isinstance(n, yaml.MappingNode):
        for k, v in n.value:
            if isinstance(k, yaml.ScalarNode) and k.value == key:
                return v
    return _Missing(sub)


def _defined(n: Any, path: str) -> None:
    if isinstance(n, _Missing):
        raise _fail(n.path, 'missing (InvalidNode)')


def as_str(n: Any, path: str) -> str:
    _defined(n, path)
    if _is_null(n):
        return 'null'
    if not isinstance(n, yaml.ScalarNode):
        raise _fail(path, f'a {_kind(n)} where a string is required (TypedBadConversion)')
    return n.value


def as_int(n: Any, path: str, bits: int = 32, unsigned: bool = False) -> int:
    _defined(n, path)
    if not isinstance(n, yaml.ScalarNode) or _is_null(n):
        raise _fail(path, f'a {_kind(n)} where an integer is required (TypedBadConversion)')
    m = re.fullmatch(r'([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)[ \t\n]*', n.value)
    if not m or (unsigned and m.group(1) == '-'):
        raise _fail(path, f'{n.value!r} is not an {"unsigned " if unsigned else ""}integer '
                    '(TypedBadConversion)')
    digits = m.group(2)
    base = 16 if digits[:2].lower() == '0x' else 8 if digits[0] == '0' and digits[1:] else 10
    value = int(digits, base) * (-1 if m.group(1) == '-' else 1)
    lo, hi = (0, 2 ** bits - 1) if unsigned else (-2 ** (bits - 1), 2 ** (bits - 1) - 1)
    if not lo <= value <= hi:
        raise _fail(path, f'{n.value!r} is out of range (TypedBadConversion)')
    return value


def as_bool(n: Any, path: str) -> bool:
    _defined(n, path)
    text = n.value if isinstance(n, yaml.ScalarNode) and not _is_null(n) else None
    flexible = text is not None and (text.islower() or text[:1].isupper() and (
        text[1:].islower() or text[1:].isupper() or not text[1:]))
    if flexible:
        for true, false in (('y', 'n'), ('yes', 'no'), ('true', 'false'), ('on', 'off')):
            if text.lower() in (true, false):
                return text.lower() == true
    raise _fail(path, f'{text!r} is not a bool (TypedBadConversion)')


def as_seq(n: Any, path: str) -> list:
    _defined(n, path)
    if not isinstance(n, yaml.SequenceNode):
        raise _fail(path, f'a {_kind(n)} where a sequence is required (TypedBadConversion)')
    return n.value


def _kind(n: Any) -> str:
    if _is_null(n):
        return 'null'
    return {yaml.ScalarNode: 'scalar', yaml.SequenceNode: 'sequence',
            yaml.MappingNode: 'map'}.get(type(n), 'node')


def load(text: str, what: str) -> Any:
    """``YAML::Load``: the node tree of a text (its null node if empty)."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as err:
        raise Rosbag2Error(f'{what}: not YAML (ParserException): {err}') from None
    return node if node is not None else yaml.ScalarNode(NULL_TAG, '')


# --- rosbag2_storage's decoders ----------------------------------------------------------

def decode_rmw_time(n: Any, path: str) -> dict:
    return {'sec': as_int(_get(n, 'sec', path), f'{path}.sec', 64, True),
            'nsec': as_int(_get(n, 'nsec', path), f'{path}.nsec', 64, True)}


def _policy(n: Any, key: str, path: str, strict: bool) -> str:
    name = as_str(n, f'{path}.{key}')
    if name not in POLICY_NAMES[key]:
        if strict and name != 'unknown':
            raise _fail(f'{path}.{key}', f'{name!r} is not an rmw {key} policy name '
                        '(rosbag2 reads it as UNKNOWN)')
        return 'unknown'
    return name


def decode_qos(n: Any, path: str, strict: bool = True) -> dict:
    """``convert<rclcpp::QoS>::decode`` (qos.cpp), with the format auto-detected."""
    hist = _get(n, 'history', path)
    _defined(hist, path)
    old = False
    try:
        old = 0 <= as_int(hist, f'{path}.history') <= 3
    except Rosbag2Error:
        pass
    out: dict[str, Any] = {}
    if old:
        out['history'] = as_int(hist, f'{path}.history')
        for key in ('reliability', 'durability', 'liveliness'):
            out[key] = as_int(_get(n, key, path), f'{path}.{key}')
        keep_last = out['history'] == 1
    else:
        for key in ('history', 'reliability', 'durability', 'liveliness'):
            out[key] = _policy(_get(n, key, path), key, path, strict)
        keep_last = out['history'] == 'keep_last'
    if keep_last:
        out['depth'] = as_int(_get(n, 'depth', path), f'{path}.depth')
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        out[key] = decode_rmw_time(_get(n, key, path), f'{path}.{key}')
    key = 'avoid_ros_namespace_conventions'
    out[key] = as_bool(_get(n, key, path), f'{path}.{key}')
    return out


def decode_qos_vector(n: Any, path: str, strict: bool = True) -> list[dict]:
    """``decode_for_version<std::vector<rclcpp::QoS>>``: defined, a sequence of profiles."""
    return [decode_qos(p, f'{path}[{i}]', strict) for i, p in enumerate(as_seq(n, path))]


def to_qos_vector(text: str, version: int, path: str, strict: bool = True) -> list[dict]:
    """``to_rclcpp_qos_vector``: an empty string is no profile, else YAML of a sequence."""
    if text == '':
        return []
    return decode_qos_vector(load(text, path), path, strict)


def decode_topic_metadata(n: Any, version: int, path: str, strict: bool = True) -> dict:
    _defined(n, path)
    out = {k: as_str(_get(n, k, path), f'{path}.{k}')
           for k in ('name', 'type', 'serialization_format')}
    qos_path = f'{path}.offered_qos_profiles'
    if version >= 9:
        out['offered_qos_profiles'] = decode_qos_vector(
            _get(n, 'offered_qos_profiles', path), qos_path, strict)
    elif version >= 4:
        out['offered_qos_profiles'] = to_qos_vector(
            as_str(_get(n, 'offered_qos_profiles', path), qos_path), version, qos_path, strict)
    if version >= 7:
        out['type_description_hash'] = as_str(_get(n, 'type_description_hash', path),
                                              f'{path}.type_description_hash')
    return out


def _ns(n: Any, key: str, path: str) -> int:
    return as_int(_get(n, key, path), f'{path}.{key}', 64, True)


def decode_file_information(n: Any, path: str) -> dict:
    return {'path': as_str(_get(n, 'path', path), f'{path}.path'),
            'starting_time': _ns(_get(n, 'starting_time', path), 'nanoseconds_since_epoch',
                                 f'{path}.starting_time'),
            'duration': _ns(_get(n, 'duration', path), 'nanoseconds', f'{path}.duration'),
            'message_count': _ns(n, 'message_count', path)}


def decode_bag_metadata(n: Any, path: str = '', strict: bool = True) -> dict:
    """``convert<rosbag2_storage::BagMetadata>::decode`` (yaml.hpp)."""
    def get(key: str) -> Any:
        return _get(n, key, path)

    def sub(key: str) -> str:
        return f'{path}.{key}' if path else key

    version = as_int(get('version'), sub('version'))
    out: dict[str, Any] = {
        'version': version,
        'storage_identifier': as_str(get('storage_identifier'), sub('storage_identifier')),
        'duration': _ns(get('duration'), 'nanoseconds', sub('duration')),
        'starting_time': _ns(get('starting_time'), 'nanoseconds_since_epoch',
                             sub('starting_time')),
        'message_count': _ns(n, 'message_count', path)}
    topics = get('topics_with_message_count')
    out['topics_with_message_count'] = [
        {'topic_metadata': decode_topic_metadata(
            _get(t, 'topic_metadata', f'{sub("topics_with_message_count")}[{i}]'), version,
            f'{sub("topics_with_message_count")}[{i}].topic_metadata', strict),
         'message_count': _ns(t, 'message_count', f'{sub("topics_with_message_count")}[{i}]')}
        for i, t in enumerate(as_seq(topics, sub('topics_with_message_count')))]
    out['relative_file_paths'] = [
        as_str(p, f'{sub("relative_file_paths")}[{i}]')
        for i, p in enumerate(as_seq(get('relative_file_paths'), sub('relative_file_paths')))]
    if version >= 3:
        for key in ('compression_format', 'compression_mode'):
            out[key] = as_str(get(key), sub(key))
    if version >= 5:
        out['files'] = [decode_file_information(f, f'{sub("files")}[{i}]')
                        for i, f in enumerate(as_seq(get('files'), sub('files')))]
    if version >= 6:
        out['custom_data'] = decode_custom_data(get('custom_data'), sub('custom_data'))
    if version >= 8:
        out['ros_distro'] = as_str(get('ros_distro'), sub('ros_distro'))
    return out


def decode_custom_data(n: Any, path: str) -> dict[str, str]:
    """``convert<std::unordered_map<std::string, std::string>>``: iterates a map (a null or a
    scalar iterates as nothing); keys and values as strings."""
    _defined(n, path)
    if isinstance(n, yaml.SequenceNode) and n.value:
        raise _fail(f'{path}[0]', 'a sequence entry where a key is required (InvalidNode)')
    if not isinstance(n, yaml.MappingNode):
        return {}
    return {as_str(k, f'{path} key'): as_str(v, f'{path}.{k.value}') for k, v in n.value}


# --- the two ways rosbag2 reads a bag ----------------------------------------------------

def read_metadata_yaml(folder: Path, strict: bool = True) -> dict:
    """``MetadataIo::read_metadata``, then the files as ``SequentialReader::open`` finds
    them, each read as `read_mcap_metadata` reads it (for ``mcap`` storage)."""
    folder = Path(folder)
    root = load((folder / 'metadata.yaml').read_text(), 'metadata.yaml')
    meta = decode_bag_metadata(_get(root, 'rosbag2_bagfile_information', ''),
                               'rosbag2_bagfile_information', strict)
    base = folder if meta['version'] >= 4 else folder.parent
    files = []
    for rel in meta['relative_file_paths']:
        f = Path(rel) if Path(rel).is_absolute() else base / rel
        if not f.is_file():
            raise Rosbag2Error(f'relative_file_paths: {rel} is not a file in {folder.name}')
        if meta['storage_identifier'] == 'mcap':
            files.append(read_mcap_metadata(f, strict))
    meta['storage_files'] = files
    return meta


def read_mcap_metadata(path: Path, strict: bool = True) -> dict:
    """``MCAPStorage::read_metadata`` (mcap_storage.cpp) on one ``.mcap`` file."""
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise Rosbag2Error(f'{path.name}: no Statistics record (bad_optional_access)')
        version, record = 8, None
        for m in reader.iter_metadata():
            if m.name != 'rosbag2':
                continue
            text = m.metadata.get('serialized_metadata', '')
            if text:
                record = decode_bag_metadata(load(text, 'serialized_metadata'),
                                             'serialized_metadata', strict)
                version = record['version']
    channels = {}
    for ch in summary.channels.values():
        if ch.schema_id not in summary.schemas:
            raise Rosbag2Error(f'{path.name}: could not find schema for topic {ch.topic}')
        qos = None
        if 'offered_qos_profiles' in ch.metadata:
            qos = to_qos_vector(ch.metadata['offered_qos_profiles'], version,
                                f'channel {ch.topic} offered_qos_profiles', strict)
        channels[ch.topic] = {'type': summary.schemas[ch.schema_id].name,
                              'serialization_format': ch.message_encoding,
                              'offered_qos_profiles': qos,
                              'type_description_hash': ch.metadata.get('topic_type_hash')}
    return {'version': version, 'record': record, 'channels': channels,
            'schemas': {s.name: (s.encoding, s.data.decode())
                        for s in summary.schemas.values()}}


def check_bag(path: Path, strict: bool = True) -> dict:
    """What ``ros2 bag info`` reads (``rosbag2_cpp/src/rosbag2_cpp/info.cpp``): a folder's
    ``metadata.yaml`` (and, as ``ros2 bag play`` opens them, its files), or a bare file's
    MCAP metadata. Raises `Rosbag2Error` where rosbag2 would throw."""
    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        return read_metadata_yaml(path, strict)
    if path.is_dir():
        raise Rosbag2Error(f'could not find metadata in bag directory {path.name}')
    return read_mcap_metadata(path, strict)


# --- the schema text rosbag2 writes ------------------------------------------------------

MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
PACKAGE_TYPENAME = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$')
PRIMITIVE_TYPES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                   'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'}


def _msg_dependencies(text: str, package: str) -> list[str]:
    """``parse_msg_dependencies``: the first word of each line (``^`` matches at the text's
    start only, as in std::regex), less the primitives; a bare name is in ``package``."""
    deps = set()
    for m in MSG_FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t not in PRIMITIVE_TYPES:
            deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


def full_text(root_type: str, share: Path) -> str:
    """``LocalMessageDefinitionSource::get_full_text`` for a message type whose ``.msg``
    files are under ``share/<pkg>/msg``."""
    seen: set[str] = set()

    def spec(type_name: str) -> tuple[str, list[str]]:
        m = PACKAGE_TYPENAME.match(type_name)
        if not m:
            raise Rosbag2Error(f'type name {type_name!r} not understood')
        text = (share / m.group(1) / 'msg' / f'{m.group(2)}.msg').read_text()
        return text, _msg_dependencies(text, m.group(1))

    def append_recursive(type_name: str) -> str:
        result, deps = spec(type_name)
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                result += '\n' + '=' * 80 + '\n' + f'MSG: {dep}\n' + append_recursive(dep)
        return result

    return append_recursive(root_type)
