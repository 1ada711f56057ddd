"""The storage under :class:`~legfoot_ros.recordings.recording.RecordingWriter`: a rosbag2 directory
of one zstd-chunked MCAP file and its ``metadata.yaml`` (rosbag2 metadata version 9). Not an API
of its own: write recordings with ``RecordingWriter``.

The MCAP file (`specification <https://mcap.dev/spec>`_) has profile ``ros2``; one ``ros2msg``
schema per message type holding the full message definition (the type's fields and, after
``===`` lines, every type it uses, as ``rosbags``' ``generate_msgdef`` and ``ros2 bag record``
write it, so Foxglove and ``ros2 bag`` decode the messages without the ROS packages); one
``cdr`` channel per topic with its ``offered_qos_profiles`` (YAML) in the channel metadata;
messages in chunks of about ``chunk_size`` bytes (uncompressed), each zstd-compressed, with
the uncompressed CRC and one message index per channel; the ``rosbag2`` metadata record; and a
summary (schemas, channels, statistics, chunk indexes, metadata index, summary offsets) that
readers seek to. A message's log time and publish time are both its ``stamp_ns``.

Recordings survive a kill: chunks are bounded by size and time and flushed as written, and
:func:`scan_mcap` / :func:`recover_mcap` read such a file record by record (each chunk
CRC-checked), keep every complete chunk and finish it with a summary (``legfoot recording
recover``).

Batches of N messages of one size (:meth:`Rosbag2McapStorage.write_rows`) become N message
records and their index entries with numpy, in one piece, instead of N Python calls; the small
records (header, schema, channel, statistics, indexes, footer) are ``mcap.records``'.

``metadata.yaml`` is what rosbag2 (Jazzy) writes for a bag of MCAP storage: version 9,
``storage_identifier: mcap``, the file in ``relative_file_paths`` and ``files``, start time and
duration (ns), message counts, and per topic its type, ``serialization_format: cdr``, QoS
profiles (policy names, Jazzy's infinite durations) and RIHS01 type hash. Compression is inside
the MCAP chunks, so the bag-level ``compression_format`` and ``compression_mode`` are empty.
"""

from __future__ import annotations

import io
import os
import struct
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, BinaryIO, Final

import numpy as np
import yaml
import zstandard
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)

from legfoot_ros import wire

__all__ = ["BAG_VERSION", "CHUNK_SIZE", "CHUNK_PERIOD_S", "METADATA_PERIOD_S", "ZSTD_LEVEL", "Rosbag2McapStorage",
           "qos_profile_v9", "bag_info", "write_bag_metadata"]

BAG_VERSION: Final = 9
"""rosbag2 metadata version written: 9 is what ROS 2 Jazzy (rosbag2 0.26) writes and reads."""

CHUNK_SIZE: Final = 1 << 20
"""Uncompressed bytes after which a chunk is closed (compressed and written)."""

CHUNK_PERIOD_S: Final = 1.0
"""Wall-clock seconds after a chunk's first record at which it is closed even if not full, so
that a process killed mid-run loses at most about this much (``legfoot recording recover``)."""

METADATA_PERIOD_S: Final = 2.0
"""``metadata.yaml`` is rewritten (atomically) after a chunk at most this often, s."""

ZSTD_LEVEL: Final = 3
"""zstd level of the chunks (the library's default; about 5 x smaller than the raw messages of a
``legfoot process`` recording)."""

MAGIC: Final = b"\x89MCAP0\r\n"
_MSG_PREFIX: Final = struct.Struct("<BQHIQQ")         # opcode, record length, channel, sequence, log, publish
_MSG_PREFIX_SIZE: Final = _MSG_PREFIX.size            # 31
_INFINITE: Final = {"sec": 9223372036, "nsec": 854775807}   # RMW_DURATION_INFINITE, as recorded by Jazzy
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _dump_yaml(data: object) -> str:
    return yaml.dump(data, Dumper=_YAML_DUMPER, default_flow_style=False, sort_keys=True, allow_unicode=True)


def qos_profile_v9(qos: wire.Qos) -> dict[str, Any]:
    """A QoS profile as rosbag2 metadata version 9 writes it (policy names; deadline, lifespan
    and liveliness lease infinite; liveliness automatic)."""
    return {"history": qos.history, "depth": qos.depth, "reliability": qos.reliability,
            "durability": qos.durability, "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE),
            "liveliness": "automatic", "liveliness_lease_duration": dict(_INFINITE),
            "avoid_ros_namespace_conventions": False}


@cache
def _qos_text(qos: wire.Qos) -> str:
    return _dump_yaml([qos_profile_v9(qos)]).strip()


@dataclass
class _Topic:
    topic: str
    msgtype: str
    qos: wire.Qos
    digest: str
    count: int = 0
    profile: dict[str, Any] | None = None         # the QoS profile as recorded (recovery), else from qos


@dataclass
class _Chunk:
    """The chunk being filled: its records (pieces, joined on close), time range, and per
    channel the (log time, offset) index entries (arrays of batches, lists of single messages)."""
    pieces: list[Any] = field(default_factory=list)
    size: int = 0
    opened: float = 0.0                                   # time.monotonic() of its first record
    start: int = 2**64 - 1
    end: int = 0
    batches: dict[int, list[np.ndarray]] = field(default_factory=dict)
    singles: dict[int, list[tuple[int, int]]] = field(default_factory=dict)


class Rosbag2McapStorage:
    """Writes a rosbag2 directory ``path`` (created; it must not exist) holding ``<name>.mcap``
    and ``metadata.yaml`` (written at once, rewritten at most every :data:`METADATA_PERIOD_S`
    after a chunk, and exactly on :meth:`close`). A chunk is closed at ``chunk_size``
    uncompressed bytes or ``chunk_period_s`` after its first record, written with its message
    indexes and flushed (no fsync: it survives a killed process, not a power cut). Channels are numbered 1, 2, ... in order of
    :meth:`add_channel`; ``type_info(msgtype)`` gives a type's ``ros2msg`` definition (the
    schema) and RIHS01 hash."""

    def __init__(self, path: Path, *, type_info: Callable[[str], tuple[str, str]], library: str,
                 chunk_size: int = CHUNK_SIZE, chunk_period_s: float = CHUNK_PERIOD_S,
                 zstd_level: int = ZSTD_LEVEL) -> None:
        self._type_info = type_info
        self.path = Path(path)
        self.path.mkdir(mode=0o755, parents=True)
        self.mcap_path = self.path / f"{self.path.name}.mcap"
        self._f: BinaryIO | None = self.mcap_path.open("xb")
        self._chunk_size = int(chunk_size)
        self._chunk_period_s = float(chunk_period_s)
        self._metadata_at = 0.0
        self._compressor = zstandard.ZstdCompressor(level=zstd_level)
        self._schemas: dict[str, Schema] = {}
        self._channels: list[Channel] = []
        self._topics: list[_Topic] = []
        self._chunk = _Chunk()
        self._chunk_indexes: list[ChunkIndex] = []
        self._start = 2**64 - 1
        self._end = 0
        self.failed: OSError | None = None
        """The write that failed (a full disk): nothing more is written, the file is left as it
        was cut (complete chunks before it: ``recover_mcap``); every later write raises it."""
        self._f.write(MAGIC)
        self._f.write(self._record(Header(profile="ros2", library=library)))
        self._f.flush()
        self._write_metadata(0, 0, 0)

    @staticmethod
    def _record(rec: Any) -> bytes:
        builder = RecordBuilder()
        rec.write(builder)
        return builder.end()

    @property
    def closed(self) -> bool:
        return self._f is None

    def _check_failed(self) -> None:
        if self.failed is not None:
            raise OSError(self.failed.errno, f"{self.failed.strerror or self.failed}; nothing written after it",
                          str(self.mcap_path))

    def _fail(self, exc: OSError) -> None:
        """A write failed: keep ``exc``, drop the open chunk, close the file without writing more
        (the torn tail is what ``recover_mcap`` drops)."""
        self.failed = exc
        self._chunk = _Chunk()
        f, self._f = self._f, None
        if f is not None:
            try:
                f.close()             # flushes what the buffer holds, if it can: past the last chunk
            except OSError:
                pass

    # -- channels and messages
    def add_channel(self, topic: str, msgtype: str, qos: wire.Qos) -> int:
        """A new channel (and the type's schema on its first use); returns its id."""
        self._check_failed()
        msgdef, digest = self._type_info(msgtype)
        schema = self._schemas.get(msgtype)
        if schema is None:
            schema = Schema(id=len(self._schemas) + 1, name=msgtype, encoding="ros2msg", data=msgdef.encode("utf-8"))
            self._schemas[msgtype] = schema
            self._add_piece(self._record(schema))
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding="cdr",
                          metadata={"offered_qos_profiles": _qos_text(qos)}, schema_id=schema.id)
        self._channels.append(channel)
        self._topics.append(_Topic(topic, msgtype, qos, digest))
        self._add_piece(self._record(channel))
        return channel.id

    def _add_piece(self, data: Any) -> None:
        if not self._chunk.pieces:
            self._chunk.opened = time.monotonic()
        self._chunk.pieces.append(data)
        self._chunk.size += len(data) if isinstance(data, bytes) else data.nbytes

    def write(self, channel_id: int, log_time: int, data: bytes) -> None:
        """One message (CDR bytes, encapsulation header included) at ``log_time`` ns."""
        self._check_failed()
        chunk = self._chunk
        chunk.singles.setdefault(channel_id, []).append((log_time, chunk.size))
        chunk.start = min(chunk.start, log_time)
        chunk.end = max(chunk.end, log_time)
        self._add_piece(_MSG_PREFIX.pack(Opcode.MESSAGE, 22 + len(data), channel_id, 0, log_time, log_time))
        self._add_piece(data)
        self._topics[channel_id - 1].count += 1
        if chunk.size >= self._chunk_size:
            self._close_chunk()
        else:
            self.flush_due()

    def flush_due(self) -> bool:
        """Close the open chunk (write and flush it) when it is older than the chunk period;
        call it from a timer when messages may stop coming. True when a chunk was written."""
        self._check_failed()
        chunk = self._chunk
        if chunk.pieces and time.monotonic() - chunk.opened >= self._chunk_period_s:
            self._close_chunk()
            return True
        return False

    def write_rows(self, channel_id: int, log_times: np.ndarray, rows: np.ndarray) -> None:
        """N messages of one size: ``rows`` (N, S) uint8 (CDR, encapsulation header included),
        ``log_times`` (N,) ns. Split over chunks as they fill."""
        self._check_failed()
        n, s = rows.shape
        if n == 0:
            return
        step = _MSG_PREFIX_SIZE + s
        rec = np.empty((n, step), dtype=np.uint8)
        prefix = np.dtype({"names": ["op", "length", "channel", "sequence", "log", "publish"],
                           "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"],
                           "offsets": [0, 1, 9, 11, 15, 23], "itemsize": step})
        head = rec.reshape(-1).view(prefix)
        head["op"] = Opcode.MESSAGE
        head["length"] = step - 9
        head["channel"] = channel_id
        head["sequence"] = 0
        times = np.asarray(log_times, dtype=np.uint64)
        head["log"] = times
        head["publish"] = times
        rec[:, _MSG_PREFIX_SIZE:] = rows
        i = 0
        while i < n:
            chunk = self._chunk
            j = min(n, i + max(1, (self._chunk_size - chunk.size + step - 1) // step))
            part = times[i:j]
            entries = np.empty((j - i, 2), dtype=np.uint64)
            entries[:, 0] = part
            entries[:, 1] = chunk.size + step * np.arange(j - i, dtype=np.uint64)
            chunk.batches.setdefault(channel_id, []).append(entries)
            chunk.start = min(chunk.start, int(part.min()))
            chunk.end = max(chunk.end, int(part.max()))
            self._add_piece(rec[i:j])
            i = j
            if chunk.size >= self._chunk_size:
                self._close_chunk()
        self._topics[channel_id - 1].count += n
        self.flush_due()

    def _close_chunk(self) -> None:
        """Compress the chunk and write it with its message indexes (entries by log time). A
        write that fails (OSError: a full disk) stops the file where it is (:meth:`_fail`) and is
        raised."""
        try:
            self._write_chunk()
        except OSError as exc:
            self._fail(exc)
            raise

    def _write_chunk(self) -> None:
        chunk, self._chunk = self._chunk, _Chunk()
        if not chunk.pieces:
            return
        assert self._f is not None
        data = b"".join(chunk.pieces)
        compressed = self._compressor.compress(data)
        has_messages = bool(chunk.batches or chunk.singles)
        start, end = (chunk.start, chunk.end) if has_messages else (0, 0)
        f = self._f
        chunk_start = f.tell()
        name = b"zstd"        # start, end, uncompressed size, CRC, compression, records
        f.write(struct.pack("<BQQQQII", Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed),
                            start, end, len(data), zlib.crc32(data), len(name)))
        f.write(name)
        f.write(struct.pack("<Q", len(compressed)))
        f.write(compressed)
        index_start = f.tell()
        offsets: dict[int, int] = {}
        for cid in sorted(set(chunk.batches) | set(chunk.singles)):
            parts = list(chunk.batches.get(cid, []))
            if cid in chunk.singles:
                parts.append(np.array(chunk.singles[cid], dtype=np.uint64).reshape(-1, 2))
            entries = np.concatenate(parts) if len(parts) > 1 else parts[0]
            entries = entries[np.lexsort((entries[:, 1], entries[:, 0]))]
            offsets[cid] = f.tell()
            f.write(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + entries.nbytes, cid, entries.nbytes))
            f.write(entries.astype("<u8").tobytes())
        index_end = f.tell()
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start,
            chunk_length=index_start - chunk_start, message_index_offsets=offsets,
            message_index_length=index_end - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))
        if has_messages:
            self._start = min(self._start, start)
            self._end = max(self._end, end)
        f.flush()    # a complete chunk is on disk (in the OS) as soon as written; no fsync (a kill, not a power cut)
        now = time.monotonic()
        if now - self._metadata_at >= METADATA_PERIOD_S:
            self._metadata_at = now
            self._write_metadata(*self._totals())

    def _totals(self) -> tuple[int, int, int]:
        """(first log time, last log time, messages) of the chunks written so far (0, 0, 0 if none)."""
        count = sum(t.count for t in self._topics) if self._chunk_indexes else 0
        return (self._start, self._end, count) if self._start <= self._end else (0, 0, 0)

    def _write_metadata(self, start: int, end: int, count: int) -> None:
        """``metadata.yaml`` of what is on disk so far (the per-topic counts are those of
        everything written, the open chunk included; ``recover`` rewrites them exactly)."""
        write_bag_metadata(self.path, bag_info(self.mcap_path.name, self._topics, start, end, count))

    # -- closing
    def close(self) -> None:
        """Write the last chunk, the rosbag2 metadata record, the summary and footer, then
        ``metadata.yaml``. Idempotent."""
        f = self._f
        if f is None:               # closed, or stopped by a failed write (left as it was cut)
            return
        try:
            self._close_chunk()
            count = sum(t.count for t in self._topics)
            start, end = (self._start, self._end) if count else (0, 0)
            info = bag_info(self.mcap_path.name, self._topics, start, end, count)
            meta_start = f.tell()
            f.write(self._record(Metadata(name="rosbag2", metadata={"serialized_metadata": _dump_yaml(info).strip()})))
            meta_end = f.tell()
            f.write(self._record(DataEnd(data_section_crc=0)))
            self._write_summary(f, start, end, count, meta_start, meta_end - meta_start)
            self._f = None
            f.close()
        except OSError as exc:      # a full disk: left as it was cut (recover_mcap finishes it)
            self.failed = self.failed or exc
            self._f = None
            try:
                f.close()
            except OSError:
                pass
            raise
        finally:
            self._f = None
        write_bag_metadata(self.path, info)

    def _write_summary(self, f: BinaryIO, start: int, end: int, count: int, meta_offset: int,
                       meta_length: int) -> None:
        write_summary(f, list(self._schemas.values()), self._channels, self._chunk_indexes,
                      {i + 1: t.count for i, t in enumerate(self._topics) if t.count}, start, end, count,
                      meta_offset, meta_length)


def _record(rec: Any) -> bytes:
    builder = RecordBuilder()
    rec.write(builder)
    return builder.end()


def write_summary(f: BinaryIO, schemas: Sequence[Schema], channels: Sequence[Channel], chunk_indexes: Sequence[ChunkIndex],
                  channel_counts: dict[int, int], start: int, end: int, count: int, meta_offset: int,
                  meta_length: int) -> None:
    """Write the MCAP summary section (schemas, channels, statistics, chunk indexes, metadata
    index, summary offsets), the footer (with the summary CRC) and the closing magic at ``f``'s
    position (just after the DataEnd record)."""
    summary_start = f.tell()
    out = bytearray()
    offsets: list[SummaryOffset] = []

    def group(opcode: Opcode, records: Sequence[Any]) -> None:
        if records:
            begin = len(out)
            for r in records:
                out.extend(_record(r))
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=len(out) - begin))

    group(Opcode.SCHEMA, list(schemas))
    group(Opcode.CHANNEL, channels)
    group(Opcode.STATISTICS, [Statistics(
        message_count=count, schema_count=len(schemas), channel_count=len(channels),
        attachment_count=0, metadata_count=1, chunk_count=len(chunk_indexes),
        message_start_time=start, message_end_time=end,
        channel_message_counts=dict(channel_counts))])
    group(Opcode.CHUNK_INDEX, chunk_indexes)
    group(Opcode.METADATA_INDEX, [MetadataIndex(offset=meta_offset, length=meta_length, name="rosbag2")])
    offset_start = summary_start + len(out)
    for o in offsets:
        out.extend(_record(o))
    footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start)
    crc = zlib.crc32(footer_head, zlib.crc32(out))
    f.write(out)
    f.write(_record(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                                summary_crc=crc)))
    f.write(MAGIC)


def bag_info(name: str, topics: Sequence[_Topic], start: int, end: int, count: int) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a bag of one MCAP file ``name`` (version 9)."""
    duration = max(0, end - start)
    return {
        "version": BAG_VERSION, "storage_identifier": "mcap", "relative_file_paths": [name],
        "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.topic, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": [t.profile or qos_profile_v9(t.qos)],
                                "type_description_hash": t.digest},
             "message_count": t.count}
            for t in topics],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": None, "ros_distro": "jazzy",
    }


def write_bag_metadata(path: Path, info: dict[str, Any]) -> None:
    """Write ``path/metadata.yaml`` atomically (a temporary file, then ``os.replace``)."""
    tmp = path / "metadata.yaml.tmp"
    tmp.write_text(_dump_yaml({"rosbag2_bagfile_information": info}), encoding="utf-8")
    os.replace(tmp, path / "metadata.yaml")


# ------------------------------------------------------------------------- scanning and recovery

class McapDamageError(Exception):
    """The MCAP data cannot be read at ``offset`` (bytes): ``reason`` says what is wrong.
    Internal: :mod:`legfoot_ros.recordings.recording` turns it into a named recording error."""

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(f"byte {offset}: {reason}")
        self.offset = offset
        self.reason = reason


@dataclass
class McapScan:
    """What :func:`scan_mcap` found: the complete chunks from the start (each CRC-checked), their
    schemas, channels and per-channel message counts, where the good data ends (``data_end``,
    bytes) and, when the scan stopped early, why (``damage``; None: every record was read up to
    the summary). ``complete``: the file ends with a valid footer and the closing magic."""
    size: int
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    start: int = 2**64 - 1
    end: int = 0
    data_end: int = len(MAGIC)
    damage: McapDamageError | None = None
    complete: bool = False
    last_entries: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    """(log time, offset) per channel of the last kept chunk when its message indexes are torn."""

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


_REC_HEAD = struct.Struct("<BQ")
MAX_CHUNK_BYTES: Final = 1 << 30
"""Uncompressed chunk size above which a chunk header is taken as damaged (ours are ~1 MiB);
a bound on what one damaged length can make a reader allocate."""


def _chunk_records(body: bytes, at: int) -> tuple[bytes, int, int, int, str]:
    """(uncompressed records, start, end, uncompressed size, compression) of a chunk record's
    body; McapDamageError on a bad size, compression or CRC."""
    try:
        start, end, usize, crc, nlen = struct.unpack_from("<QQQII", body, 0)
        comp = body[32:32 + nlen].decode("ascii")
        (rlen,) = struct.unpack_from("<Q", body, 32 + nlen)
    except (struct.error, UnicodeDecodeError):
        raise McapDamageError(at, "a chunk header that cannot be parsed") from None
    raw = body[40 + nlen:40 + nlen + rlen]
    if len(raw) != rlen:
        raise McapDamageError(at, f"a chunk of {rlen} bytes of records holds {len(raw)}")
    if usize > MAX_CHUNK_BYTES:
        raise McapDamageError(at, f"a chunk that says it holds {usize} bytes (more than {MAX_CHUNK_BYTES})")
    if comp == "zstd":
        try:
            data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
        except zstandard.ZstdError as exc:
            raise McapDamageError(at, f"a chunk that does not decompress ({exc})") from None
    elif comp == "lz4":                   # other writers' (ros2 bag record's presets)
        try:
            import lz4.frame
            data = lz4.frame.decompress(raw)
        except ImportError:
            raise McapDamageError(at, "an lz4 chunk, and the lz4 package is not installed") from None
        except RuntimeError as exc:
            raise McapDamageError(at, f"a chunk that does not decompress ({exc})") from None
    elif comp == "":
        data = raw
    else:
        raise McapDamageError(at, f"a chunk compressed with {comp!r} (expected zstd, lz4 or none)")
    if len(data) != usize:
        raise McapDamageError(at, f"a chunk of {len(data)} bytes where its header says {usize}")
    if crc and zlib.crc32(data) != crc:
        raise McapDamageError(at, "a chunk whose CRC does not match its content (damaged bytes)")
    return data, start, end, usize, comp


def _read_inner(data: bytes, at: int, scan: McapScan, entries: dict[int, list[tuple[int, int]]] | None,
                counts: dict[int, int]) -> tuple[int, int]:
    """Schemas, channels and messages of a chunk's records into ``scan`` / ``counts``;
    (first, last) log time. ``entries``: collect the (log time, offset) index entries too."""
    pos, n = 0, len(data)
    lo, hi = 2**64 - 1, 0
    unpack = _REC_HEAD.unpack_from
    msg = struct.Struct("<HIQ").unpack_from
    while pos < n:
        if n - pos < 9:
            raise McapDamageError(at, "a chunk whose last record is cut")
        op, length = unpack(data, pos)
        body = pos + 9
        if body + length > n:
            raise McapDamageError(at, "a chunk whose records run past its end")
        if op == Opcode.MESSAGE:
            if length < 22:
                raise McapDamageError(at, "a message record shorter than its header")
            cid, _, log = msg(data, body)
            if cid not in scan.channels:
                raise McapDamageError(at, f"a message on channel {cid}, which no channel record defines")
            counts[cid] = counts.get(cid, 0) + 1
            lo, hi = min(lo, log), max(hi, log)
            if entries is not None:
                entries.setdefault(cid, []).append((log, pos))
        elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
            try:
                stream = ReadDataStream(io.BytesIO(data[body:body + length]))
                rec = Schema.read(stream) if op == Opcode.SCHEMA else Channel.read(stream)
            except Exception:                            # noqa: BLE001 - mcap raises several types
                raise McapDamageError(at, f"a {'schema' if op == Opcode.SCHEMA else 'channel'} record that cannot "
                                          "be parsed") from None
            (scan.schemas if op == Opcode.SCHEMA else scan.channels)[rec.id] = rec
        pos = body + length
    return lo, hi


def scan_mcap(path: Path, *, messages: bool = True) -> McapScan:
    """Read an MCAP file written by :class:`Rosbag2McapStorage` record by record from the start,
    up to its DataEnd record or the first record that is cut or damaged; every chunk is
    decompressed and its CRC checked; ``messages`` False: the messages are not counted (a
    check, several times faster). Never raises on damaged content (``McapScan.damage``);
    OSError if the file cannot be read."""
    size = path.stat().st_size
    scan = McapScan(size=size)
    with path.open("rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            scan.data_end = 0
            scan.damage = McapDamageError(0, "no MCAP magic at the start" if size else "an empty file")
            return scan
        pos = len(MAGIC)
        pending: tuple[int, int, int, int, int, str] | None = None    # the last chunk: start, length, times, size, compression
        index_offsets: dict[int, int] = {}

        def finish(at: int) -> None:
            nonlocal pending
            if pending is not None:
                c_start, c_len, lo, hi, usize, comp = pending
                has = lo <= hi
                scan.chunk_indexes.append(ChunkIndex(
                    message_start_time=lo if has else 0, message_end_time=hi if has else 0,
                    chunk_start_offset=c_start, chunk_length=c_len, message_index_offsets=dict(index_offsets),
                    message_index_length=at - (c_start + c_len), compression=comp,
                    compressed_size=comp_sizes[c_start], uncompressed_size=usize))
                if has:
                    scan.start, scan.end = min(scan.start, lo), max(scan.end, hi)
                pending = None
                index_offsets.clear()

        comp_sizes: dict[int, int] = {}
        while True:
            head = f.read(9)
            if len(head) < 9:
                scan.damage = McapDamageError(pos, "the file ends inside a record header" if head
                                              else "the file ends before its DataEnd record")
                break
            op, length = _REC_HEAD.unpack(head)
            if pos + 9 + length > size:
                scan.damage = McapDamageError(pos, f"a record of {length} bytes that runs past the end of the file "
                                                   f"({size} bytes)")
                break
            if op == Opcode.CHUNK:
                finish(pos)
                body = f.read(length)
                known = dict(scan.schemas), dict(scan.channels)
                try:
                    data, c_lo, c_hi, usize, comp = _chunk_records(body, pos)
                    (nlen,) = struct.unpack_from("<I", body, 28)
                    comp_sizes[pos] = length - (40 + nlen)
                    entries: dict[int, list[tuple[int, int]]] = {}
                    counts: dict[int, int] = {}
                    if messages:
                        lo, hi = _read_inner(data, pos, scan, entries, counts)
                    else:
                        lo, hi = (c_lo, c_hi) if c_lo or c_hi else (2**64 - 1, 0)
                except McapDamageError as exc:
                    scan.schemas, scan.channels = known    # nothing of a dropped chunk is kept
                    scan.damage = exc
                    break
                for cid, k in counts.items():
                    scan.counts[cid] = scan.counts.get(cid, 0) + k
                pending = (pos, 9 + length, lo, hi, usize, comp)
                scan.data_end = pos + 9 + length
                scan.last_entries = entries
            elif op == Opcode.MESSAGE_INDEX:
                if pending is None:
                    scan.damage = McapDamageError(pos, "a message index that follows no chunk")
                    break
                body = f.read(length)
                (cid,) = struct.unpack_from("<H", body, 0)
                index_offsets[cid] = pos
                scan.data_end = pos + 9 + length
            elif op == Opcode.DATA_END:
                finish(pos)
                scan.last_entries = {}
                scan.data_end = pos
                f.seek(size - len(MAGIC) - 29)
                tail = f.read(29 + len(MAGIC))
                scan.complete = (len(tail) == 29 + len(MAGIC) and tail[-len(MAGIC):] == MAGIC
                                 and tail[0] == Opcode.FOOTER)
                if not scan.complete:
                    scan.damage = McapDamageError(size, "no footer and closing magic after the DataEnd record")
                return scan
            elif op in (Opcode.HEADER, Opcode.METADATA, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.ATTACHMENT):
                finish(pos)
                scan.last_entries = {}
                if op in (Opcode.SCHEMA, Opcode.CHANNEL):     # other writers put them outside chunks too
                    try:
                        _read_inner(head + f.read(length), pos, scan, None, {})
                    except McapDamageError as exc:
                        scan.damage = exc
                        break
                else:
                    f.seek(length, 1)
                scan.data_end = pos + 9 + length
            else:
                scan.damage = McapDamageError(pos, f"an unexpected record (opcode 0x{op:02x}) in the data section")
                break
            pos += 9 + length
        # torn: the last chunk's message indexes may be incomplete; they are dropped and rebuilt
        # on recovery (from last_entries)
        if pending is not None:
            c_end = pending[0] + pending[1]
            scan.data_end = c_end
            index_offsets.clear()
            finish(c_end)
        return scan


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover_mcap` did: chunks and messages kept, bytes dropped from the torn tail,
    and why the tail was dropped."""
    chunks: int
    messages: int
    counts: dict[str, int]
    dropped_bytes: int
    reason: str | None
    already_complete: bool


def recover_mcap(bag: Path, mcap_path: Path, *, digest: Callable[[str, str], str]) -> Recovery:
    """Finish an MCAP file cut short (its writer killed): keep every complete chunk from the
    start (CRC-checked), drop the torn tail, rebuild the last chunk's message indexes if they
    are torn, write the rosbag2 metadata record, the summary, footer and magic, and rewrite
    ``bag/metadata.yaml`` with the true counts. ``digest(topic, msgtype)`` gives a topic's RIHS01
    type hash. A complete file only gets its ``metadata.yaml`` rewritten if it lacks one.
    McapDamageError if the file is not an MCAP file at all."""
    scan = scan_mcap(mcap_path)
    if scan.data_end == 0:
        assert scan.damage is not None
        raise scan.damage
    by_topic = {}
    topics = []
    for cid in sorted(scan.channels):
        ch = scan.channels[cid]
        schema = scan.schemas.get(ch.schema_id)
        msgtype = schema.name if schema is not None else ""
        profile = None
        text = ch.metadata.get("offered_qos_profiles", "")
        try:
            loaded = yaml.safe_load(text) if text else None
            profile = loaded[0] if isinstance(loaded, list) and loaded and isinstance(loaded[0], dict) else None
        except yaml.YAMLError:
            profile = None
        t = _Topic(ch.topic, msgtype, None, digest(ch.topic, msgtype), scan.counts.get(cid, 0),  # type: ignore[arg-type]
                   profile or qos_profile_v9(wire.RECORDED_STREAM_QOS))
        topics.append(t)
        by_topic[ch.topic] = t.count
    count = scan.message_count
    start, end = (scan.start, scan.end) if count else (0, 0)
    info = bag_info(mcap_path.name, topics, start, end, count)
    if scan.complete:
        if not (bag / "metadata.yaml").is_file():
            write_bag_metadata(bag, info)
        return Recovery(len(scan.chunk_indexes), count, by_topic, 0, None, True)
    dropped = scan.size - scan.data_end
    with mcap_path.open("r+b") as f:
        f.seek(max(0, scan.size - len(MAGIC)))
        if f.read(len(MAGIC)) == MAGIC and scan.damage is not None:
            # closed, then damaged: truncating would throw away the intact chunks after the damage
            raise McapDamageError(scan.damage.offset, f"{scan.damage.reason} in a closed recording (not cut short); "
                                                      "not truncated")
        f.truncate(scan.data_end)
        f.seek(scan.data_end)
        last = scan.chunk_indexes[-1] if scan.chunk_indexes else None
        if last is not None and scan.last_entries and not last.message_index_offsets:
            offsets: dict[int, int] = {}
            begin = f.tell()
            for cid in sorted(scan.last_entries):
                entries = np.array(sorted(scan.last_entries[cid]), dtype="<u8")
                offsets[cid] = f.tell()
                f.write(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + entries.nbytes, cid, entries.nbytes))
                f.write(entries.tobytes())
            scan.chunk_indexes[-1] = ChunkIndex(
                message_start_time=last.message_start_time, message_end_time=last.message_end_time,
                chunk_start_offset=last.chunk_start_offset, chunk_length=last.chunk_length,
                message_index_offsets=offsets, message_index_length=f.tell() - begin,
                compression=last.compression, compressed_size=last.compressed_size,
                uncompressed_size=last.uncompressed_size)
        meta_start = f.tell()
        f.write(_record(Metadata(name="rosbag2", metadata={"serialized_metadata": _dump_yaml(info).strip()})))
        meta_end = f.tell()
        f.write(_record(DataEnd(data_section_crc=0)))
        write_summary(f, [scan.schemas[k] for k in sorted(scan.schemas)], [scan.channels[k] for k in sorted(scan.channels)],
                      scan.chunk_indexes, {k: v for k, v in scan.counts.items() if v}, start, end, count,
                      meta_start, meta_end - meta_start)
        f.flush()
        os.fsync(f.fileno())
    write_bag_metadata(bag, info)
    reason = scan.damage.reason if scan.damage is not None else None
    return Recovery(len(scan.chunk_indexes), count, by_topic, dropped, reason, False)
