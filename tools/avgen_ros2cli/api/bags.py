"""rosbag2 bags through ``rosbags``: writing (crash-safe), reading, ``ros2 bag info`` text, reindexing.

ROS-free apart from the ament index: message definitions come from the installed ``.msg`` files,
concatenated the way rosbag2's local definition source does (root text, then each dependency after
a line of 80 ``=`` and ``MSG: pkg/Type``), so MCAP readers without the types installed
(Foxglove, rosbags) can decode the bag. The rclpy side (subscribing, publishing) is
``bag_transport``.

Crash safety. A recorder killed with SIGKILL cannot write MCAP's summary and footer. The writer
therefore closes a chunk and flushes the file every ``flush()`` (and rewrites ``metadata.yaml``
atomically), so a killed recording keeps every message up to its last flush. Such a file cannot
be opened by readers that need the footer (``rosbags``); :class:`Bag` reads it with the ``mcap``
library's stream reader up to its last complete record (:func:`scan_mcap`), and :func:`reindex`
rewrites it as a complete MCAP file and rebuilds ``metadata.yaml``.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import sqlite3
import struct
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from ament_index_python import has_resource
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError
from rosidl_adapter.parser import parse_message_string

MCAP_MAGIC = b"\x89MCAP0\r\n"
DELIMITER = "=" * 80 + "\n"
STORAGE_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}
METADATA = "metadata.yaml"
VERSION = 9


class BagError(Exception):
    """A bag that cannot be read or written as asked; the message says why (no traceback)."""


class TypeNotInstalled(BagError):
    """A message type whose definition (package or .msg file) is not installed here."""


# -- message definitions ---------------------------------------------------------------------------
def split_type(name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, namespace, Type)."""
    parts = name.split("/")
    if len(parts) == 2 and all(parts):
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    raise BagError(f"invalid message type name '{name}' (expected pkg/msg/Type)")


def definition_path(name: str) -> Path:
    """The installed ``.msg`` file of a type (TypeNotInstalled if the package or file is missing)."""
    pkg, namespace, typ = split_type(name)
    prefix = has_resource("packages", pkg)
    if not prefix:
        raise TypeNotInstalled(f"message type '{name}' is not installed here (no package '{pkg}')")
    path = Path(prefix) / "share" / pkg / namespace / f"{typ}.msg"
    if not path.is_file():
        raise TypeNotInstalled(f"message type '{name}' is not installed here (no {path})")
    return path


def _dependencies(name: str, text: str) -> list[str]:
    """Sorted ``pkg/Type`` names of the non-primitive fields of a .msg text."""
    pkg, _, typ = split_type(name)
    spec = parse_message_string(pkg, typ, text)
    deps = {f"{f.type.pkg_name or pkg}/{f.type.type}" for f in spec.fields if not f.type.is_primitive_type()}
    return sorted(deps)


def message_definition(name: str) -> str:
    """The full ros2msg definition of an installed type: its text, then every type it uses."""
    seen: set[str] = set()

    def append(type_name: str) -> str:
        text = definition_path(type_name).read_text()
        out = text
        for dep in _dependencies(type_name, text):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep)
        return out

    return append(name)


def typestore_for(definitions: dict[str, str]):
    """A rosbags typestore holding exactly the given ``{type: full ros2msg definition}``."""
    store = get_typestore(Stores.EMPTY)
    for name, text in definitions.items():
        try:
            store.register(get_types_from_msg(text, name))
        except (TypesysError, ValueError, KeyError) as exc:
            raise BagError(f"cannot parse the definition of '{name}': {exc}") from None
    return store


def type_hash(name: str, definition: str) -> str:
    """RIHS01 hash of a type from its definition text (what rosbag2 stores as type_description_hash)."""
    return typestore_for({name: definition}).hash_rihs01(name)


def is_service_event(topic: str, typ: str) -> bool:
    return topic.endswith("/_service_event") and "/srv/" in typ and typ.endswith("_Event")


# -- the bag model ---------------------------------------------------------------------------------
@dataclass
class Topic:
    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos: list[Qos] = field(default_factory=list)
    type_hash: str = ""
    count: int = 0
    definition: str = ""  # full ros2msg text ("" when the storage does not carry it)


@dataclass
class BagInfo:
    path: Path
    storage_id: str
    files: list[str]
    topics: list[Topic]
    start_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    ros_distro: str = ""
    version: int = VERSION
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] | None = None
    file_stats: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def bag_size(self) -> int:
        base = self.path if self.path.is_dir() else self.path.parent
        return sum((base / f).stat().st_size for f in self.files if (base / f).exists())

    def topic(self, name: str) -> Topic | None:
        return next((t for t in self.topics if t.name == name), None)


def _qos_dicts(profiles: list[Qos]) -> list[dict]:
    return [dict(d) for d in dump_qos_v9(list(profiles))]


def metadata_dict(info: BagInfo) -> dict:
    """The ``metadata.yaml`` content of rosbag2's version 9 layout."""
    return {
        "rosbag2_bagfile_information": {
            "version": VERSION,
            "storage_identifier": info.storage_id,
            "duration": {"nanoseconds": int(info.duration_ns)},
            "starting_time": {"nanoseconds_since_epoch": int(info.start_ns)},
            "message_count": int(info.message_count),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": _qos_dicts(t.offered_qos),
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": int(t.count),
                }
                for t in info.topics
            ],
            "compression_format": info.compression_format,
            "compression_mode": info.compression_mode,
            "relative_file_paths": list(info.files),
            "files": info.file_stats
            or [
                {
                    "path": f,
                    "starting_time": {"nanoseconds_since_epoch": int(info.start_ns)},
                    "duration": {"nanoseconds": int(info.duration_ns)},
                    "message_count": int(info.message_count),
                }
                for f in info.files
            ],
            "custom_data": info.custom_data or None,
            "ros_distro": info.ros_distro,
        }
    }


def write_metadata(directory: Path, info: BagInfo) -> None:
    """Write ``metadata.yaml`` atomically (a reader never sees half a file)."""
    tmp = directory / (METADATA + ".tmp")
    tmp.write_text(yaml.safe_dump(metadata_dict(info), sort_keys=False, default_flow_style=False))
    os.replace(tmp, directory / METADATA)


def read_metadata(directory: Path) -> BagInfo:
    """Parse a bag's ``metadata.yaml`` (rosbag2 versions up to 9); BagError says what is wrong."""
    path = directory / METADATA
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise BagError(f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise BagError(
            f"{path} is not valid YAML{where} (truncated?); `ros2 bag reindex {directory}` rebuilds it"
        ) from None
    try:
        meta = doc["rosbag2_bagfile_information"]
        version = int(meta["version"])
        if version > VERSION:
            raise BagError(f"{path}: rosbag2 metadata version {version} is newer than this tool reads ({VERSION})")
        topics = []
        for entry in meta.get("topics_with_message_count") or []:
            tm = entry["topic_metadata"]
            try:
                qos = parse_qos(tm.get("offered_qos_profiles") or [])
            except (ReaderError, KeyError, TypeError) as exc:
                raise BagError(f"{path}: offered_qos_profiles of {tm['name']} cannot be parsed ({exc})") from None
            topics.append(
                Topic(
                    tm["name"],
                    tm["type"],
                    tm.get("serialization_format", "cdr"),
                    qos,
                    tm.get("type_description_hash", "") or "",
                    int(entry.get("message_count", 0)),
                )
            )
        return BagInfo(
            path=directory,
            storage_id=str(meta["storage_identifier"]),
            files=[Path(p).name for p in meta["relative_file_paths"]],
            topics=topics,
            start_ns=int(meta["starting_time"]["nanoseconds_since_epoch"]),
            duration_ns=int(meta["duration"]["nanoseconds"]),
            message_count=int(meta["message_count"]),
            ros_distro=str(meta.get("ros_distro") or ""),
            version=version,
            compression_format=meta.get("compression_format") or "",
            compression_mode=meta.get("compression_mode") or "",
            custom_data=meta.get("custom_data"),
            file_stats=list(meta.get("files") or []),
        )
    except (KeyError, TypeError, ValueError) as exc:
        what = f"lacks {exc}" if isinstance(exc, KeyError) else f"has an invalid entry ({exc})"
        raise BagError(f"{path} {what}: truncated, or not a rosbag2 metadata file") from None


# -- MCAP files ------------------------------------------------------------------------------------
def mcap_is_closed(path: Path) -> bool:
    """The file starts with MCAP's magic and ends with its footer (a recorder closed it)."""
    with path.open("rb") as f:
        head = f.read(8)
        if head != MCAP_MAGIC:
            return False
        f.seek(0, os.SEEK_END)
        size = f.tell()
        if size < 8 + 9 + 37:
            return False
        f.seek(size - 37)
        tail = f.read(37)
    return tail[-8:] == MCAP_MAGIC and tail[0] == 0x02


@dataclass
class McapScan:
    """What a linear scan of an MCAP file found, up to its last complete record."""

    schemas: dict[int, tuple[str, str, str]] = field(default_factory=dict)  # id -> (name, encoding, text)
    channels: dict[int, tuple[str, int, str, dict[str, str]]] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)  # (log_time, channel, data)
    complete: bool = False  # the data section ended properly
    problem: str = ""  # why the scan stopped early


MAX_CHUNK_BYTES = 1 << 30  # a chunk's decompressed size; rosbags and rosbag2 write chunks of about 1 MB


def _add_record(scan: McapScan, record: object) -> None:
    from mcap.records import Channel, Message, Schema

    if isinstance(record, Schema):
        scan.schemas[record.id] = (record.name, record.encoding, record.data.decode())
    elif isinstance(record, Channel):
        scan.channels[record.id] = (record.topic, record.schema_id, record.message_encoding, dict(record.metadata))
    elif isinstance(record, Message):
        scan.messages.append((record.log_time, record.channel_id, bytes(record.data)))


def scan_mcap(path: Path) -> McapScan:
    """Read an MCAP file record by record with the ``mcap`` library's stream reader (no summary or
    index needed), stopping at the first incomplete or damaged record: a killed writer, a lost block.
    Memory stays bounded: no record may claim more than the file holds, no chunk more than
    MAX_CHUNK_BYTES decompressed, and chunk CRCs are checked."""
    from mcap.exceptions import EndOfFile, McapError
    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader, breakup_chunk

    scan = McapScan()
    size = path.stat().st_size
    with path.open("rb") as f:
        magic = f.read(8)
        if len(magic) < 8 or magic != MCAP_MAGIC:
            raise BagError(f"{path} is not an MCAP file ({'empty or truncated' if len(magic) < 8 else 'bad magic'})")
        f.seek(0)
        reader = StreamReader(f, emit_chunks=True, validate_crcs=True, record_size_limit=size)
        done = 8  # bytes of complete records
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    if record.uncompressed_size > MAX_CHUNK_BYTES:
                        scan.problem = f"a chunk at byte {done} claims {record.uncompressed_size} bytes"
                        break
                    for inner in breakup_chunk(record, validate_crc=True):
                        _add_record(scan, inner)
                else:
                    _add_record(scan, record)
                done = f.tell()
                if isinstance(record, (DataEnd, Footer)):  # the data section is complete
                    scan.complete = True
                    break
        except (EndOfFile, struct.error) as exc:
            if f.tell() < size:  # not at the end: a record's fields contradict its length
                scan.problem = f"corrupt record at byte {done} ({exc or type(exc).__name__})"
            elif done >= size:
                scan.problem = "the file ends without MCAP's summary and footer"
            else:
                scan.problem = f"the file ends inside a record at byte {done} ({size - done} of its bytes there)"
        except (McapError, UnicodeDecodeError, ValueError, RuntimeError, OSError) as exc:
            scan.problem = (
                f"corrupt record at byte {done} ({str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__})"
            )
        except Exception as exc:  # zstandard.ZstdError, lz4's errors: a damaged chunk
            scan.problem = f"corrupt chunk at byte {done} ({type(exc).__name__}: {str(exc)[:160]})"
    scan.messages.sort(key=lambda m: m[0])
    return scan


# -- reading ---------------------------------------------------------------------------------------
def storage_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.iterdir() if p.suffix in (".mcap", ".db3") and p.is_file())


def _storage_id(path: Path) -> str:
    return "mcap" if path.suffix == ".mcap" else "sqlite3"


def _recover_sqlite(path: Path) -> bool:
    """Roll back a hot journal a killed writer left (rosbags opens databases read-only, immutable)."""
    journal = path.with_name(path.name + "-journal")
    if not journal.exists():
        return False
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("SELECT count(*) FROM messages").fetchone()
    return True


def sqlite_is_closed(path: Path) -> bool:
    """The database was closed by its writer: rosbag2 and rosbags store the metadata row at close."""
    _recover_sqlite(path)
    try:
        with contextlib.closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as db:
            tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if "metadata" not in tables:
                return "messages" in tables  # an old schema without the table: nothing to tell
            return db.execute("SELECT count(*) FROM metadata").fetchone()[0] > 0
    except sqlite3.DatabaseError as exc:
        raise BagError(f"{path} is not a readable sqlite3 database ({exc})") from None


def storage_is_closed(path: Path) -> bool:
    return mcap_is_closed(path) if path.suffix == ".mcap" else sqlite_is_closed(path)


@dataclass
class _Source:
    """One storage file: read through rosbags, or from a scan when it was never closed."""

    path: Path
    reader: Reader | None = None
    scan: McapScan | None = None
    topics: dict[int, Topic] = field(default_factory=dict)  # connection / channel id -> topic


class Bag:
    """An open bag: ``info`` (what ``ros2 bag info`` prints) and ``messages()`` in time order.

    Bags with ``metadata.yaml`` and closed storage files are read through rosbags' Reader; a
    missing ``metadata.yaml`` or an MCAP file without footer (a killed recorder) is read from its
    storage files directly, with a warning in ``info.warnings``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"Bag path '{path}' does not exist!")
        self._reader: Reader | None = None
        self._sources: list[_Source] = []
        try:
            self.info = self._open()
        except BaseException:
            self.close()
            raise

    # -- opening --------------------------------------------------------------------------------
    def _open(self) -> BagInfo:
        meta: BagInfo | None = None
        if self.path.is_file():
            directory, files = self.path.parent, [self.path]
        else:
            directory = self.path
            if (directory / METADATA).exists():
                meta = read_metadata(directory)
                files = [directory / f for f in meta.files]
                missing = [str(f) for f in files if not f.exists()]
                if missing:
                    raise BagError(f"files listed in {directory / METADATA} are missing: {', '.join(missing)}")
            else:
                files = storage_files(directory)
                if not files:
                    raise BagError(f"'{directory}' has no {METADATA} and no .mcap or .db3 file: not a rosbag2 bag")
        for f in files:
            if f.suffix == ".mcap" and f.stat().st_size < 8:
                raise BagError(f"{f} is not an MCAP file (empty or truncated)")
        unclosed = [f for f in files if not storage_is_closed(f)]
        if meta is not None and not unclosed:
            return self._open_with_rosbags(directory, meta)
        if meta is not None and meta.compression_mode:
            raise BagError(f"{unclosed[0]} is not a closed MCAP file (compressed bags cannot be recovered)")
        return self._open_files(directory, files, meta, unclosed)

    def _open_with_rosbags(self, directory: Path, meta: BagInfo) -> BagInfo:
        try:
            self._reader = Reader(directory)
            self._reader.open()
        except (ReaderError, OSError, KeyError, ValueError) as exc:
            raise BagError(f"cannot read bag '{directory}': {exc}") from None
        by_name = {t.name: t for t in meta.topics}
        for conn in self._reader.connections:
            topic = by_name.get(conn.topic)
            if topic is not None and conn.msgdef.data:
                topic.definition = conn.msgdef.data
        self._by_connection = {c.id: by_name.get(c.topic) for c in self._reader.connections}
        return meta

    def _open_files(self, directory: Path, files: list[Path], meta: BagInfo | None, unclosed: list[Path]) -> BagInfo:
        warnings = []
        if meta is None:
            warnings.append(
                f"{directory / METADATA} is missing: read the storage files directly "
                f"(`ros2 bag reindex {directory}` writes it)"
            )
        topics: dict[tuple[str, str], Topic] = {}
        file_stats, start, stop, count = [], None, None, 0
        for f in files:
            source = _Source(f)
            if f in unclosed and f.suffix == ".mcap":
                source.scan = scan_mcap(f)
                warnings.append(
                    f"{f.name} was not closed ({source.scan.problem or 'no summary'}; a recorder that was "
                    f"killed?): read its {len(source.scan.messages)} complete messages "
                    f"(`ros2 bag reindex {directory}` rewrites it with an index)"
                )
                for cid, (name, sid, encoding, metadata) in source.scan.channels.items():
                    schema = source.scan.schemas.get(sid, ("", "", ""))
                    topic = topics.setdefault((name, schema[0]), Topic(name, schema[0], encoding))
                    topic.definition = topic.definition or schema[2]
                    if not topic.offered_qos and metadata.get("offered_qos_profiles"):
                        with contextlib.suppress(ReaderError, KeyError, TypeError):
                            topic.offered_qos = parse_qos(metadata["offered_qos_profiles"])
                    topic.type_hash = topic.type_hash or metadata.get("topic_type_hash", "")
                    source.topics[cid] = topic
                stamps = [m[0] for m in source.scan.messages]
                for _t, cid, _d in source.scan.messages:
                    if cid in source.topics:
                        source.topics[cid].count += 1
            else:
                if f in unclosed:
                    warnings.append(
                        f"{f.name} was not closed (a recorder that was killed?): read its committed messages "
                        f"(`ros2 bag reindex {directory}` marks it closed)"
                    )
                try:
                    source.reader = Reader(f)
                    source.reader.open()
                except (ReaderError, OSError, KeyError, ValueError) as exc:
                    raise BagError(f"cannot read {f}: {exc}") from None
                for conn in source.reader.connections:
                    topic = topics.setdefault(
                        (conn.topic, conn.msgtype), Topic(conn.topic, conn.msgtype, conn.ext.serialization_format)
                    )
                    topic.definition = topic.definition or conn.msgdef.data
                    topic.offered_qos = topic.offered_qos or list(conn.ext.offered_qos_profiles)
                    topic.type_hash = topic.type_hash or conn.digest
                    topic.count += conn.msgcount
                    source.topics[conn.id] = topic
                r = source.reader
                stamps = [r.start_time, r.end_time - 1] if r.message_count else []
            n = len(source.scan.messages) if source.scan else source.reader.message_count
            count += n
            if stamps:
                start = min(stamps) if start is None else min(start, min(stamps))
                stop = max(stamps) if stop is None else max(stop, max(stamps))
            file_stats.append(
                {
                    "path": f.name,
                    "starting_time": {"nanoseconds_since_epoch": int(min(stamps)) if stamps else 0},
                    "duration": {"nanoseconds": int(max(stamps) - min(stamps)) if stamps else 0},
                    "message_count": n,
                }
            )
            self._sources.append(source)
        listed = list(topics.values())
        if meta is not None:  # keep what metadata.yaml knows (QoS, hashes, topics without messages yet)
            for known in meta.topics:
                found = next((t for t in listed if t.name == known.name and t.type == known.type), None)
                if found is None:
                    listed.append(
                        Topic(known.name, known.type, known.serialization_format, known.offered_qos, known.type_hash)
                    )
                else:
                    found.offered_qos = found.offered_qos or known.offered_qos
                    found.type_hash = found.type_hash or known.type_hash
        return BagInfo(
            path=directory if self.path.is_dir() else self.path,
            storage_id=_storage_id(files[0]) if meta is None else meta.storage_id,
            files=[f.name for f in files],
            topics=listed,
            start_ns=start or 0,
            duration_ns=(stop - start) if start is not None else 0,
            message_count=count,
            ros_distro=meta.ros_distro if meta is not None else "",
            custom_data=meta.custom_data if meta is not None else None,
            file_stats=file_stats,
            warnings=warnings,
        )

    # -- messages -------------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[Topic, int, bytes]]:
        """(topic, receive time [ns], CDR bytes) in time order, of all or the named topics."""
        wanted = None if topics is None else set(topics)
        if self._reader is not None:
            conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            try:
                for conn, t, data in self._reader.messages(conns):
                    yield self._by_connection[conn.id], t, bytes(data)
            except ReaderError as exc:
                raise BagError(f"cannot read bag '{self.path}': {exc}") from None
            return
        for source in self._sources:
            if source.scan is not None:
                for t, cid, data in source.scan.messages:
                    topic = source.topics.get(cid)
                    if topic is not None and (wanted is None or topic.name in wanted):
                        yield topic, t, data
                continue
            conns = [c for c in source.reader.connections if wanted is None or c.topic in wanted]
            if conns:
                for conn, t, data in source.reader.messages(conns):
                    yield source.topics[conn.id], t, bytes(data)

    def close(self) -> None:
        if self._reader is not None:
            with contextlib.suppress(Exception):
                self._reader.close()
            self._reader = None
        for source in self._sources:
            if source.reader is not None:
                with contextlib.suppress(Exception):
                    source.reader.close()
        self._sources = []

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- writing ---------------------------------------------------------------------------------------
class BagWriter:
    """A rosbag2 bag being recorded through rosbags' Writer, with ``flush()`` for crash safety.

    ``flush()`` ends the current MCAP chunk (or commits the sqlite3 transaction) and rewrites
    ``metadata.yaml``: after it, a SIGKILL loses nothing written before."""

    def __init__(self, path: str | Path, storage_id: str = "mcap", ros_distro: str | None = None) -> None:
        if storage_id not in STORAGE_SUFFIX:
            raise BagError(f"unknown storage '{storage_id}' (one of {', '.join(STORAGE_SUFFIX)})")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"Output folder '{self.path}' already exists.")
        plugin = StoragePlugin.MCAP if storage_id == "mcap" else StoragePlugin.SQLITE3
        self.storage_id = storage_id
        self._writer = Writer(self.path, version=VERSION, storage_plugin=plugin)
        self.topics: list[Topic] = []
        self._connections: list[Any] = []
        self.start_ns: int | None = None
        self.stop_ns: int | None = None
        self.ros_distro = ros_distro if ros_distro is not None else os.environ.get("ROS_DISTRO", "jazzy")
        self._dirty = False
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create bag '{self.path}': {exc}") from None
        self.file_name = self._writer.storage.path.name
        self._write_metadata()

    def add_topic(self, topic: Topic) -> int:
        """Register a topic (definition and hash must be set); returns its handle for ``write``."""
        if not topic.definition or not topic.type_hash:
            raise BagError(f"topic {topic.name}: a message definition and a type hash are needed to record it")
        try:
            conn = self._writer.add_connection(
                topic.name,
                topic.type,
                msgdef=topic.definition,
                rihs01=topic.type_hash,
                serialization_format=topic.serialization_format,
                offered_qos_profiles=list(topic.offered_qos),
            )
        except WriterError as exc:
            raise BagError(f"cannot add topic {topic.name}: {exc}") from None
        topic.count = 0
        self.topics.append(topic)
        self._connections.append(conn)
        self._dirty = True
        return len(self.topics) - 1

    def write(self, handle: int, timestamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[handle], int(timestamp_ns), data)
        self.topics[handle].count += 1
        self.start_ns = timestamp_ns if self.start_ns is None else min(self.start_ns, timestamp_ns)
        self.stop_ns = timestamp_ns if self.stop_ns is None else max(self.stop_ns, timestamp_ns)
        self._dirty = True

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    def flush(self) -> None:
        """Make everything written so far survive a crash."""
        if not self._dirty:
            return
        storage = self._writer.storage
        if self.storage_id == "mcap":
            if storage.chunk.msgs:  # rosbags' pending chunk: end it so it reaches the file
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()
        self._write_metadata()
        self._dirty = False

    def close(self) -> BagInfo:
        """Write MCAP's summary and footer (or the sqlite3 metadata) and the final metadata.yaml."""
        try:
            self._writer.close()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot close bag '{self.path}': {exc}") from None
        return self._write_metadata()

    def info(self) -> BagInfo:
        start = self.start_ns or 0
        duration = (self.stop_ns - self.start_ns) if self.start_ns is not None else 0
        return BagInfo(
            path=self.path,
            storage_id=self.storage_id,
            files=[self.file_name],
            topics=list(self.topics),
            start_ns=start,
            duration_ns=duration,
            message_count=self.message_count,
            ros_distro=self.ros_distro,
        )

    def _write_metadata(self) -> BagInfo:
        info = self.info()
        write_metadata(self.path, info)
        return info


# -- reindex ---------------------------------------------------------------------------------------
def _definitions_hash(topic: Topic) -> str:
    if topic.type_hash:
        return topic.type_hash
    if topic.definition:
        return type_hash(topic.type, topic.definition)
    try:
        return type_hash(topic.type, message_definition(topic.type))
    except BagError:
        raise BagError(f"topic {topic.name}: no type hash, and the type '{topic.type}' is not installed") from None


def _rewrite_mcap(bag: Bag, source: _Source) -> None:
    """Write the messages of an unclosed MCAP file into a complete one, then replace it."""
    tmp = source.path.parent / f".reindex-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        writer = Writer(tmp / source.path.stem, version=VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        conns = {}
        for cid, topic in source.topics.items():
            known = bag.info.topic(topic.name)
            definition = topic.definition or (known.definition if known else "")
            if not definition:
                definition = message_definition(topic.type)
            conns[cid] = writer.add_connection(
                topic.name,
                topic.type,
                msgdef=definition,
                rihs01=_definitions_hash(topic),
                serialization_format=topic.serialization_format,
                offered_qos_profiles=list(topic.offered_qos),
            )
        for t, cid, data in source.scan.messages:
            if cid in conns:
                writer.write(conns[cid], t, data)
        writer.close()
        os.replace(tmp / source.path.stem / f"{source.path.stem}.mcap", source.path)
    except (WriterError, OSError) as exc:
        raise BagError(f"cannot rewrite {source.path}: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def reindex(directory: str | Path) -> tuple[BagInfo, list[str]]:
    """Rebuild ``metadata.yaml`` from the storage files; an MCAP file a killed recorder left without
    summary and footer is first rewritten as a complete one (its complete messages kept).
    Returns the new info and what was repaired."""
    directory = Path(directory)
    if not directory.exists():
        raise BagError(f"Bag path '{directory}' does not exist!")
    if not directory.is_dir():
        raise BagError(f"{directory} is not a bag folder")
    old = None
    if (directory / METADATA).exists():
        with contextlib.suppress(BagError):
            old = read_metadata(directory)
    files = storage_files(directory)
    if not files:
        raise BagError(f"'{directory}' has no .mcap or .db3 file: nothing to reindex")
    moved = directory / (METADATA + ".reindex")
    if (directory / METADATA).exists():
        os.replace(directory / METADATA, moved)  # read the files themselves, not a stale index
    repaired = []
    try:
        with Bag(directory) as bag:
            unclosed_db = [s.path for s in bag._sources if s.path.suffix == ".db3" and not sqlite_is_closed(s.path)]
            for source in bag._sources:
                if source.scan is not None:
                    _rewrite_mcap(bag, source)
                    repaired.append(
                        f"{source.path.name}: rewritten with summary and footer "
                        f"({len(source.scan.messages)} messages kept; {source.scan.problem or 'no summary'})"
                    )
            topics_meta = {t.name: t for t in (old.topics if old else [])}
        with Bag(directory) as bag:
            info = bag.info
        for t in info.topics:
            known = topics_meta.get(t.name)
            if known is not None:
                t.offered_qos = t.offered_qos or known.offered_qos
                t.type_hash = t.type_hash or known.type_hash
        info.ros_distro = (old.ros_distro if old else "") or os.environ.get("ROS_DISTRO", "")
        info.custom_data = old.custom_data if old else None
        info.warnings = []
        text = yaml.safe_dump(metadata_dict(info)["rosbag2_bagfile_information"], sort_keys=False)
        for db in unclosed_db:  # the metadata row its writer would have stored at close
            with contextlib.closing(sqlite3.connect(db)) as conn:
                conn.execute("INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)", (VERSION, text))
                conn.commit()
            repaired.append(f"{db.name}: marked closed ({info.message_count} committed messages)")
        write_metadata(directory, info)
    except BaseException:
        if moved.exists() and not (directory / METADATA).exists():
            os.replace(moved, directory / METADATA)
        raise
    moved.unlink(missing_ok=True)
    return info, repaired


# -- ros2 bag info ---------------------------------------------------------------------------------
def format_size(size: int) -> str:
    value, units, i = float(size), ["B", "KiB", "MiB", "GiB", "TiB"], 0
    while value >= 1024 and i < 4:
        value /= 1024
        i += 1
    return f"{value:.0f} {units[i]}" if i == 0 else f"{value:.1f} {units[i]}"


def _seconds(ns: int) -> str:
    sec, frac = divmod(int(ns), 1_000_000_000)
    return f"{sec}.{frac:09d}"


def format_time(ns: int) -> str:
    sec, frac = divmod(int(ns), 1_000_000_000)
    local = time.localtime(sec)
    return f"{time.strftime('%b %e %Y', local)} {time.strftime('%H:%M:%S', local)}.{frac:09d} ({_seconds(ns)})"


def format_info(info: BagInfo, sort: str = "name") -> str:
    """The text ``ros2 bag info`` prints (rosbag2 Jazzy's layout)."""
    pad = " " * 19
    key = {"name": lambda t: t.name, "type": lambda t: (t.type, t.name), "count": lambda t: (-t.count, t.name)}[sort]
    topics = sorted((t for t in info.topics if not is_service_event(t.name, t.type)), key=key)
    services = sorted((t for t in info.topics if is_service_event(t.name, t.type)), key=key)
    lines = [""]
    lines.append("Files:             " + (info.files[0] if info.files else ""))
    lines += [pad + f for f in info.files[1:]]
    lines.append(f"Bag size:          {format_size(info.bag_size)}")
    lines.append(f"Storage id:        {info.storage_id}")
    lines.append(f"ROS Distro:        {info.ros_distro or 'unknown'}")
    lines.append(f"Duration:          {_seconds(info.duration_ns)}s")
    lines.append(f"Start:             {format_time(info.start_ns)}")
    lines.append(f"End:               {format_time(info.start_ns + info.duration_ns)}")
    lines.append(f"Messages:          {info.message_count - sum(t.count for t in services)}")

    def row(t: Topic) -> str:
        return f"Topic: {t.name} | Type: {t.type} | Count: {t.count} | Serialization Format: {t.serialization_format}"

    first = "Topic information: "
    lines.append(first + (row(topics[0]) if topics else ""))
    lines += [pad + row(t) for t in topics[1:]]
    lines.append(f"Service:           {len(services)}")
    service_rows = [
        f"Service: {re.sub(r'/_service_event$', '', t.name)} | Type: {t.type[: -len('_Event')]} | "
        f"Event Count: {t.count} | Serialization Format: {t.serialization_format}"
        for t in services
    ]
    lines.append("Service information: " + (service_rows[0] if service_rows else ""))
    lines += [" " * 21 + r for r in service_rows[1:]]
    return "\n".join(lines)


def deserializer(topics: Iterable[Topic]):
    """``decode(topic, data) -> message`` through rosbags, from the definitions the bag carries
    (or the installed ones) - an independent check of what rclpy wrote."""
    definitions = {}
    for t in topics:
        definitions[t.type] = t.definition or message_definition(t.type)
    store = typestore_for(definitions)

    def decode(topic: Topic, data: bytes) -> object:
        return store.deserialize_cdr(data, topic.type)

    return decode


__all__ = [
    "Bag",
    "BagError",
    "BagInfo",
    "BagWriter",
    "Topic",
    "TypeNotInstalled",
    "format_info",
    "message_definition",
    "reindex",
    "scan_mcap",
    "type_hash",
]
