"""The storage under :class:`~legfoot_ros.adapters.recording.RecordingWriter`: a rosbag2 directory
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

import struct
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, BinaryIO, Final

import numpy as np
import yaml
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)

from legfoot_ros import wire

__all__ = ["BAG_VERSION", "CHUNK_SIZE", "ZSTD_LEVEL", "Rosbag2McapStorage", "qos_profile_v9"]

BAG_VERSION: Final = 9
"""rosbag2 metadata version written: 9 is what ROS 2 Jazzy (rosbag2 0.26) writes and reads."""

CHUNK_SIZE: Final = 1 << 20
"""Uncompressed bytes after which a chunk is closed (compressed and written)."""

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


@dataclass
class _Chunk:
    """The chunk being filled: its records (pieces, joined on close), time range, and per
    channel the (log time, offset) index entries (arrays of batches, lists of single messages)."""
    pieces: list[Any] = field(default_factory=list)
    size: int = 0
    start: int = 2**64 - 1
    end: int = 0
    batches: dict[int, list[np.ndarray]] = field(default_factory=dict)
    singles: dict[int, list[tuple[int, int]]] = field(default_factory=dict)


class Rosbag2McapStorage:
    """Writes a rosbag2 directory ``path`` (created; it must not exist) holding ``<name>.mcap``
    and, on :meth:`close`, ``metadata.yaml``. Channels are numbered 1, 2, ... in order of
    :meth:`add_channel`; ``type_info(msgtype)`` gives a type's ``ros2msg`` definition (the
    schema) and RIHS01 hash."""

    def __init__(self, path: Path, *, type_info: Callable[[str], tuple[str, str]], library: str,
                 chunk_size: int = CHUNK_SIZE, zstd_level: int = ZSTD_LEVEL) -> None:
        self._type_info = type_info
        self.path = Path(path)
        self.path.mkdir(mode=0o755, parents=True)
        self.mcap_path = self.path / f"{self.path.name}.mcap"
        self._f: BinaryIO | None = self.mcap_path.open("xb")
        self._chunk_size = int(chunk_size)
        self._compressor = zstandard.ZstdCompressor(level=zstd_level)
        self._schemas: dict[str, Schema] = {}
        self._channels: list[Channel] = []
        self._topics: list[_Topic] = []
        self._chunk = _Chunk()
        self._chunk_indexes: list[ChunkIndex] = []
        self._start = 2**64 - 1
        self._end = 0
        self._f.write(MAGIC)
        self._f.write(self._record(Header(profile="ros2", library=library)))

    @staticmethod
    def _record(rec: Any) -> bytes:
        builder = RecordBuilder()
        rec.write(builder)
        return builder.end()

    @property
    def closed(self) -> bool:
        return self._f is None

    # -- channels and messages
    def add_channel(self, topic: str, msgtype: str, qos: wire.Qos) -> int:
        """A new channel (and the type's schema on its first use); returns its id."""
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
        self._chunk.pieces.append(data)
        self._chunk.size += len(data) if isinstance(data, bytes) else data.nbytes

    def write(self, channel_id: int, log_time: int, data: bytes) -> None:
        """One message (CDR bytes, encapsulation header included) at ``log_time`` ns."""
        chunk = self._chunk
        chunk.singles.setdefault(channel_id, []).append((log_time, chunk.size))
        chunk.start = min(chunk.start, log_time)
        chunk.end = max(chunk.end, log_time)
        self._add_piece(_MSG_PREFIX.pack(Opcode.MESSAGE, 22 + len(data), channel_id, 0, log_time, log_time))
        self._add_piece(data)
        self._topics[channel_id - 1].count += 1
        if chunk.size >= self._chunk_size:
            self._close_chunk()

    def write_rows(self, channel_id: int, log_times: np.ndarray, rows: np.ndarray) -> None:
        """N messages of one size: ``rows`` (N, S) uint8 (CDR, encapsulation header included),
        ``log_times`` (N,) ns. Split over chunks as they fill."""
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

    def _close_chunk(self) -> None:
        """Compress the chunk and write it with its message indexes (entries by log time)."""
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

    # -- closing
    def close(self) -> None:
        """Write the last chunk, the rosbag2 metadata record, the summary and footer, then
        ``metadata.yaml``. Idempotent."""
        f = self._f
        if f is None:
            return
        try:
            self._close_chunk()
            count = sum(t.count for t in self._topics)
            start, end = (self._start, self._end) if count else (0, 0)
            info = self._bag_info(start, end, count)
            meta_start = f.tell()
            f.write(self._record(Metadata(name="rosbag2", metadata={"serialized_metadata": _dump_yaml(info).strip()})))
            meta_end = f.tell()
            f.write(self._record(DataEnd(data_section_crc=0)))
            self._write_summary(f, start, end, count, meta_start, meta_end - meta_start)
        finally:
            self._f = None
            f.close()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(_dump_yaml({"rosbag2_bagfile_information": info}), encoding="utf-8")
        tmp.replace(self.path / "metadata.yaml")

    def _write_summary(self, f: BinaryIO, start: int, end: int, count: int, meta_offset: int,
                       meta_length: int) -> None:
        summary_start = f.tell()
        out = bytearray()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[Any]) -> None:
            if records:
                begin = len(out)
                for r in records:
                    out.extend(self._record(r))
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                             group_length=len(out) - begin))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [Statistics(
            message_count=count, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=0, metadata_count=1, chunk_count=len(self._chunk_indexes),
            message_start_time=start, message_end_time=end,
            channel_message_counts={i + 1: t.count for i, t in enumerate(self._topics) if t.count})])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, [MetadataIndex(offset=meta_offset, length=meta_length, name="rosbag2")])
        offset_start = summary_start + len(out)
        for o in offsets:
            out.extend(self._record(o))
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(out))
        f.write(out)
        f.write(self._record(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                                    summary_crc=crc)))
        f.write(MAGIC)

    def _bag_info(self, start: int, end: int, count: int) -> dict[str, Any]:
        duration = max(0, end - start)
        name = self.mcap_path.name
        return {
            "version": BAG_VERSION, "storage_identifier": "mcap", "relative_file_paths": [name],
            "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.topic, "type": t.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": [qos_profile_v9(t.qos)],
                                    "type_description_hash": t.digest},
                 "message_count": t.count}
                for t in self._topics],
            "compression_format": "", "compression_mode": "",
            "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": None, "ros_distro": "jazzy",
        }
