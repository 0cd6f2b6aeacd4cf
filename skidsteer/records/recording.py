"""MCAP recording of one simulation run (DESIGN.md section 7).

A recording holds three protobuf channels, a ``scenario`` metadata record and attachments:

- ``/boom/state``     ``skidsteer.BoomState``       every logging sample (fields: ``BOOM_FIELDS``)
- ``/observer/state`` ``skidsteer.ObserverState``   every observer step (``OBSERVER_FIELDS``)
- ``/tf``             ``foxglove.FrameTransforms``  body poses, parent frame ``"world"``
- metadata ``scenario`` (str -> str), attachments such as ``skidsteer.xml`` (the MJCF)

log_time = publish_time = simulation time in integer nanoseconds, ``round(t_s * 1e9)``; the
``sequence`` field is the row index within the channel. Files are deterministic (no wall-clock
time or random value is written; the header's library string is fixed), so the same inputs give
the same bytes. Writing is crash-safe: a partial file of this writer's own beside ``NAME``
(:func:`skidsteer.records.atomic.partial_name`) is written, finished, fsynced and then renamed
over ``NAME``; on any error it is removed and nothing else is touched, and two writers to one
``NAME`` leave the complete file of the one that finished last.
The file is framed here in bulk (``_write_mcap``: Message records built with numpy, chunks
joined from whole runs of records, the few other records through ``mcap.records``) in exactly
the bytes ``mcap.writer.Writer`` produces with its defaults when the messages are added one by
one (tests compare the two byte for byte, chunk splits included): ~1 MiB zstd chunks whose first
also holds the schema and channel records, a MessageIndex per channel after each chunk, and a
summary with schemas, channels, statistics, chunk/attachment/metadata indexes and offsets.

The two skidsteer message types are built here from ``descriptor_pb2`` at import time (no protoc
step). Rows are serialised directly from numpy arrays into the protobuf wire format (every field
written, in field-number order), which is valid protobuf that any decoder reads; it differs from
``SerializeToString()`` only in that zero values are written explicitly instead of omitted.

Opening a recording in Rerun 0.41, which decodes protobuf MCAP channels natively into typed
Arrow columns (no JSON blobs)::

    rerun mcap check recordings/lower-fast_0kg.mcap            # headless structure check
    rerun mcap convert recordings/lower-fast_0kg.mcap \\
        --timeline-type duration -o lower-fast_0kg.rrd          # headless conversion to .rrd
    rerun lower-fast_0kg.rrd                                    # view (needs a display)
    rerun recordings/lower-fast_0kg.mcap                       # or open the MCAP directly

or from Python, headless::

    import rerun as rr
    reader = rr.chunk.McapReader(path, timeline_type="duration_ns")
    reader.stream().write_rrd("run.rrd", application_id="skidsteer", recording_id="run")
    # or reader.stream().to_chunks() / .collect() to inspect the Arrow data in memory

``--timeline-type duration`` / ``timeline_type="duration_ns"`` makes the ``message_log_time``
timeline a duration (simulation time since t = 0); opened directly, the viewer shows it as a
timestamp on 1970-01-01. Each BoomState/ObserverState row arrives as one Arrow struct column
(``skidsteer.BoomState:message``, fields typed double/int32/bool); ``/tf`` becomes Rerun
``Transform3D`` rows with ``child_frame``/``parent_frame``. Plotting single fields as time
series needs a ``rerun.chunk.Lens`` over that struct (the viewing code's job). Set ``CI=1``
when scripting the ``rerun`` CLI to keep its usage analytics off.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mcap.writer as _mcap_writer
import numpy as np
import zstandard
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError
from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import CRCValidationError
from mcap.writer import CompressionType
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set

from skidsteer import signals
from skidsteer.records.atomic import partial_name
from skidsteer.signals import FieldKind

__all__ = [
    "ATTACHMENT_MEDIA_TYPES",
    "BOOM_FIELDS",
    "BOOM_TOPIC",
    "BoomState",
    "LIBRARY",
    "OBSERVER_FIELDS",
    "OBSERVER_TOPIC",
    "ObserverState",
    "Recording",
    "TF_PARENT_FRAME",
    "TF_TOPIC",
    "TfArrays",
    "read_recording",
    "write_recording",
]

# The fields of each message, from the one signal table (its order is the field-number order).
_BOOM_SPEC: tuple[tuple[str, FieldKind], ...] = tuple(
    (sig.name, sig.kind) for sig in signals.channel("boom")
)
_OBSERVER_SPEC: tuple[tuple[str, FieldKind], ...] = tuple(
    (sig.name, sig.kind) for sig in signals.channel("observer")
)
BOOM_FIELDS: tuple[str, ...] = signals.names("boom")
OBSERVER_FIELDS: tuple[str, ...] = signals.names("observer")

BOOM_TOPIC = "/boom/state"
# What every reader of a recording needs of /boom/state (older and newer field sets may add
# or lack others).
REQUIRED_BOOM_FIELDS = ("t_s", "p_a_pa", "p_b_pa", "dp_pa", "v_mps", "disp_m3", "quadrant")
OBSERVER_TOPIC = "/observer/state"
TF_TOPIC = "/tf"
TF_PARENT_FRAME = "world"
METADATA_NAME = "scenario"
# Fixed so that files do not depend on the installed mcap version (versions go into metadata).
LIBRARY = "skidsteer.recording/1"
PROTO_FILE_NAME = "skidsteer/recording.proto"
ATTACHMENT_MEDIA_TYPES: dict[str, str] = {
    ".xml": "application/xml",
    ".json": "application/json",
    ".toml": "application/toml",
    ".txt": "text/plain",
    ".csv": "text/csv",
}
_NP_DTYPE: dict[FieldKind, type[np.generic]] = {
    "double": np.float64,
    "int32": np.int32,
    "bool": np.bool_,
}
_PB_TYPE: dict[FieldKind, int] = {
    "double": descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
    "int32": descriptor_pb2.FieldDescriptorProto.TYPE_INT32,
    "bool": descriptor_pb2.FieldDescriptorProto.TYPE_BOOL,
}
_WIRE_TYPE: dict[FieldKind, int] = {"double": 1, "int32": 0, "bool": 0}  # I64 / VARINT


def _pick_compression() -> CompressionType:
    # mcap imports zstandard/lz4 optionally; both compress deterministically (single-threaded,
    # no dictionaries), so the choice only changes size, never reproducibility.
    if getattr(_mcap_writer, "zstandard", None) is not None:
        return CompressionType.ZSTD
    if getattr(_mcap_writer, "lz4", None) is not None:
        return CompressionType.LZ4
    return CompressionType.NONE


_COMPRESSION = _pick_compression()


# Encoded rows of one channel: (n, size) uint8 when all rows have one size, else one bytes each.
Payloads = np.ndarray | list[bytes]
# (t_s (T,), body names, pos (T, B, 3), quat_wxyz (T, B, 4))
TfArrays = tuple[np.ndarray, list[str], np.ndarray, np.ndarray]


def file_descriptor(
    table: Sequence[signals.Signal] = signals.SIGNALS,
) -> descriptor_pb2.FileDescriptorProto:
    """The protobuf file of the recording's two messages, one field per signal of ``table``."""
    fdp = descriptor_pb2.FileDescriptorProto(
        name=PROTO_FILE_NAME, package="skidsteer", syntax="proto3"
    )
    for msg_name, chan in (("BoomState", "boom"), ("ObserverState", "observer")):
        msg = fdp.message_type.add(name=msg_name)
        spec = [(sig.name, sig.kind) for sig in signals.channel(chan, table)]
        for number, (name, kind) in enumerate(spec, start=1):
            msg.field.add(
                name=name,
                number=number,
                type=_PB_TYPE[kind],
                label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
                json_name=name,
            )
    return fdp


_FILE_PROTO = file_descriptor()
# A private pool, so that re-importing this module never clashes with the default pool.
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_FILE_PROTO)
BoomState: type[Any] = message_factory.GetMessageClass(
    _POOL.FindMessageTypeByName("skidsteer.BoomState")
)
ObserverState: type[Any] = message_factory.GetMessageClass(
    _POOL.FindMessageTypeByName("skidsteer.ObserverState")
)


def _schema_data() -> bytes:
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(_FILE_PROTO)
    return fds.SerializeToString(deterministic=True)


_SKIDSTEER_SCHEMA = _schema_data()
_TF_SCHEMA = build_file_descriptor_set(FrameTransforms).SerializeToString(deterministic=True)


@dataclass
class Recording:
    """Contents of a recording, as returned by :func:`read_recording`.

    ``boom``/``observer`` map field name to a 1-D array (float64, int32 for ``quadrant``, bool
    for alarms); ``tf`` is ``(t_s, body_names, pos (T,B,3), quat_wxyz (T,B,4))`` with ``t_s``
    from the integer-ns log time.
    """

    boom: dict[str, np.ndarray]
    observer: dict[str, np.ndarray] | None
    tf: TfArrays | None
    metadata: dict[str, str]
    attachments: dict[str, bytes]
    attachment_media_types: dict[str, str] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# Encoding


def _varint(value: int) -> bytes:
    # Negative int32 values are sign-extended to 64 bits, as protobuf does (10 bytes).
    if value < 0:
        value += 1 << 64
    out = bytearray()
    while True:
        low = value & 0x7F
        value >>= 7
        if value:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _t_ns(t_s: np.ndarray, what: str) -> np.ndarray:
    if t_s.size and not np.all(np.isfinite(t_s)):
        raise ValueError(f"{what}: t_s contains non-finite values")
    if t_s.size and t_s.min() < 0.0:
        raise ValueError(f"{what}: t_s must be >= 0 (MCAP times are unsigned), got {t_s.min()}")
    if t_s.size > 1 and np.any(np.diff(t_s) < 0.0):
        k = int(np.argmax(np.diff(t_s) < 0.0))
        raise ValueError(
            f"{what}: t_s must be non-decreasing, but t_s[{k + 1}]={t_s[k + 1]!r} < "
            f"t_s[{k}]={t_s[k]!r}"
        )
    return np.rint(t_s * 1e9).astype(np.int64)


def _validate_columns(
    what: str, spec: tuple[tuple[str, FieldKind], ...], cols: Mapping[str, Any]
) -> dict[str, np.ndarray]:
    """Check every field is present, 1-D, of equal length and representable; convert dtypes."""
    names = [name for name, _ in spec]
    missing = [n for n in names if n not in cols]
    if missing:
        raise ValueError(f"{what}: missing field(s) {missing}")
    unknown = sorted(set(cols) - set(names))
    if unknown:
        raise ValueError(f"{what}: unknown field(s) {unknown}; known fields: {names}")
    out: dict[str, np.ndarray] = {}
    n_ref: int | None = None
    for name, kind in spec:
        arr = np.asarray(cols[name])
        if arr.ndim != 1:
            raise ValueError(f"{what}: field {name!r} must be 1-D, got shape {arr.shape}")
        if n_ref is None:
            n_ref = arr.shape[0]
        elif arr.shape[0] != n_ref:
            raise ValueError(
                f"{what}: field {name!r} has length {arr.shape[0]}, expected {n_ref} "
                f"(length of {names[0]!r})"
            )
        if kind == "double":
            try:
                out[name] = arr.astype(np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{what}: field {name!r} is not numeric: {exc}") from exc
        elif kind == "bool":
            if arr.dtype != np.bool_:
                if not np.issubdtype(arr.dtype, np.number) or not np.all((arr == 0) | (arr == 1)):
                    raise ValueError(f"{what}: field {name!r} must be bool or 0/1")
            out[name] = arr.astype(np.bool_)
        else:  # int32
            if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.number):
                raise ValueError(f"{what}: field {name!r} must be integer, got {arr.dtype}")
            if not np.issubdtype(arr.dtype, np.integer) and not (
                np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))
            ):
                raise ValueError(f"{what}: field {name!r} must hold integer values")
            # Range-check before casting: a cast of an out-of-range value is undefined.
            if arr.size and (np.any(arr < -(2**31)) or np.any(arr > 2**31 - 1)):
                raise ValueError(f"{what}: field {name!r} is out of int32 range")
            out[name] = arr.astype(np.int32)
    return out


def _encode_rows(
    spec: tuple[tuple[str, FieldKind], ...], cols: dict[str, np.ndarray], msg_type: type[Any]
) -> Payloads:
    """Serialise every row to protobuf bytes, vectorised through one numpy record array: rows
    ``(n, size)`` uint8, or one ``bytes`` per row from the fallback.

    Each row is a fixed-size record: (tag, value) for every field in field-number order. An
    int32 field fits this layout when all its varints have the same width (the usual case,
    quadrant 1-4); otherwise fall back to protobuf's own serializer (slower, same content).
    """
    n = len(cols[spec[0][0]])
    layout: list[tuple[str, str, tuple[int, ...]]] = []
    fill: list[tuple[str, np.ndarray]] = []
    for number, (name, kind) in enumerate(spec, start=1):
        tag = np.frombuffer(_varint((number << 3) | _WIRE_TYPE[kind]), np.uint8)
        layout.append((f"_tag{number}", "u1", tag.shape))
        fill.append((f"_tag{number}", tag))
        if kind == "double":
            layout.append((name, "<f8", ()))
            fill.append((name, cols[name]))
        elif kind == "bool":
            layout.append((name, "u1", ()))
            fill.append((name, cols[name].astype(np.uint8)))
        else:
            values, inverse = np.unique(cols[name], return_inverse=True)
            encoded = [_varint(int(v)) for v in values]
            widths = {len(e) for e in encoded}
            if len(widths) > 1:
                return _encode_rows_slow(spec, cols, msg_type)
            width = widths.pop() if widths else 1
            table = np.frombuffer(b"".join(encoded), np.uint8).reshape(-1, width)
            layout.append((name, "u1", (width,)))
            fill.append((name, table[inverse.reshape(-1)]))
    records = np.empty(n, dtype=np.dtype(layout))  # packed (align=False): no padding bytes
    for name, values in fill:
        records[name] = values
    return records.view(np.uint8).reshape(n, records.dtype.itemsize)


def _encode_rows_slow(
    spec: tuple[tuple[str, FieldKind], ...], cols: dict[str, np.ndarray], msg_type: type[Any]
) -> list[bytes]:
    names = [name for name, _ in spec]
    lists = [cols[name].tolist() for name in names]
    msg = msg_type()
    rows: list[bytes] = []
    for values in zip(*lists, strict=True):
        for name, value in zip(names, values, strict=True):
            setattr(msg, name, value)
        rows.append(msg.SerializeToString())
    return rows


def _validate_tf(tf: Sequence[Any]) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray]:
    if len(tf) != 4:
        raise ValueError("tf must be (t_s, body_names, pos (T,B,3), quat_wxyz (T,B,4))")
    t_s = np.asarray(tf[0], dtype=np.float64)
    names = [str(n) for n in tf[1]]
    pos = np.asarray(tf[2], dtype=np.float64)
    quat = np.asarray(tf[3], dtype=np.float64)
    if t_s.ndim != 1:
        raise ValueError(f"tf: t_s must be 1-D, got shape {t_s.shape}")
    n_t, n_b = t_s.shape[0], len(names)
    if len(set(names)) != n_b:
        raise ValueError(f"tf: body names must be unique, got {names}")
    if pos.shape != (n_t, n_b, 3):
        raise ValueError(f"tf: pos has shape {pos.shape}, expected {(n_t, n_b, 3)}")
    if quat.shape != (n_t, n_b, 4):
        raise ValueError(f"tf: quat_wxyz has shape {quat.shape}, expected {(n_t, n_b, 4)}")
    return t_s, names, pos, quat


def _encode_tf(
    t_ns: np.ndarray, names: list[str], pos: np.ndarray, quat: np.ndarray
) -> list[bytes]:
    """One FrameTransforms message per time step. A template message is reused: same bytes as
    building fresh messages, measured 2.4x faster (9 ms vs 22 ms for 1000 x 4 bodies)."""
    msg = FrameTransforms()
    for name in names:
        msg.transforms.add(parent_frame_id=TF_PARENT_FRAME, child_frame_id=name)
    transforms = list(msg.transforms)
    parts = [(tr.timestamp, tr.translation, tr.rotation) for tr in transforms]
    rows: list[bytes] = []
    pos_l = pos.tolist()
    quat_l = quat.tolist()
    for k, t in enumerate(t_ns.tolist()):
        sec, nsec = divmod(t, 1_000_000_000)
        for (stamp, tra, rot), p, q in zip(parts, pos_l[k], quat_l[k], strict=True):
            stamp.seconds = sec
            stamp.nanos = nsec
            tra.x, tra.y, tra.z = p
            rot.w, rot.x, rot.y, rot.z = q  # MuJoCo wxyz -> foxglove fields x, y, z, w
        rows.append(msg.SerializeToString(deterministic=True))
    return rows


def _metadata_strings(metadata: Mapping[str, Any]) -> dict[str, str]:
    for key in metadata:
        if not isinstance(key, str):
            raise TypeError(f"metadata keys must be str, got {key!r}")
    out: dict[str, str] = {}
    for key in sorted(metadata):  # sorted: byte-identical files whatever the dict order
        value = metadata[key]
        out[key] = (
            value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=_json)
        )
    return out


def _json(value: Any) -> Any:
    # numpy scalars and arrays in parameter dicts; anything else is the caller's bug.
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"metadata value of type {type(value).__name__} is not JSON-serialisable")


def _media_type(name: str) -> str:
    return ATTACHMENT_MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")


def _fsync_dir(directory: Path) -> None:
    # Makes the rename durable; not all platforms allow opening a directory.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --------------------------------------------------------------------------------------------
# MCAP file, framed in bulk

_MAGIC = _mcap_writer.MCAP0_MAGIC
# A Message record without its data: opcode, record length, channel_id, sequence, log_time,
# publish_time, all little-endian and packed (31 bytes).
_MESSAGE_HEADER = np.dtype(
    [("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"), ("log", "<u8"), ("pub", "<u8")]
)
_HEADER_SIZE = _MESSAGE_HEADER.itemsize
_INDEX_ENTRY = np.dtype([("log", "<u8"), ("offset", "<u8")])


# Sampled floats barely compress: zstd's default level 3 leaves 71 % of a 10 s run, level 1
# 74 %, at 2.7 times the speed (4.5 instead of 12 ms), which keeps writing under 10 % of a run.
ZSTD_LEVEL = 1


def _zstd_compress(data: bytes) -> bytes:
    return _mcap_writer.zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(data)


def _compress(data: bytes) -> tuple[str, bytes]:
    """Compress one chunk as mcap's Writer does (one-shot frame), at ``ZSTD_LEVEL``."""
    if _COMPRESSION == CompressionType.ZSTD:
        return "zstd", _zstd_compress(data)
    if _COMPRESSION == CompressionType.LZ4:
        return "lz4", _mcap_writer.lz4.frame.compress(data)
    return "", data


def _records(*records: Any) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def _message_index(channel_id: int, log_times: np.ndarray, offsets: np.ndarray) -> bytes:
    """A MessageIndex record: (log_time, offset in the chunk's records) of each message."""
    entries = np.empty(len(log_times), _INDEX_ENTRY)
    entries["log"] = log_times
    entries["offset"] = offsets
    body = entries.tobytes()
    head = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body))
    return head + body


def _message_records(
    channel_id: int, t_ns: np.ndarray, payloads: Payloads
) -> tuple[bytes, np.ndarray]:
    """All Message records of one channel in row order (sequence = row index), and the size of
    each record."""
    n = len(t_ns)
    fixed = isinstance(payloads, np.ndarray)
    if fixed:
        lengths = np.full(n, payloads.shape[1], np.int64)
    else:
        lengths = np.fromiter(map(len, payloads), np.int64, n)
    sizes = lengths + _HEADER_SIZE
    headers = np.empty(n, _MESSAGE_HEADER)
    headers["op"] = Opcode.MESSAGE
    headers["len"] = sizes - 9  # the record length excludes the opcode and the length itself
    headers["ch"] = channel_id
    headers["seq"] = np.arange(n, dtype=np.int64) & 0xFFFFFFFF
    headers["log"] = t_ns
    headers["pub"] = t_ns
    if fixed:
        out = np.empty((n, _HEADER_SIZE + payloads.shape[1]), np.uint8)
        out[:, :_HEADER_SIZE] = headers.view(np.uint8).reshape(n, _HEADER_SIZE)
        out[:, _HEADER_SIZE:] = payloads
        return out.tobytes(), sizes
    raw = headers.tobytes()
    parts: list[bytes] = [b""] * (2 * n)
    parts[0::2] = [raw[i : i + _HEADER_SIZE] for i in range(0, n * _HEADER_SIZE, _HEADER_SIZE)]
    parts[1::2] = payloads
    return b"".join(parts), sizes


def _first_seen(ids: np.ndarray) -> list[int]:
    """Distinct values of ``ids`` in order of first appearance (mcap's dict insertion order)."""
    values, first = np.unique(ids, return_index=True)
    return [int(v) for v in values[np.argsort(first)]]


class _Emitter:
    """Writes records one after the other, keeping the file offset and the CRC of the data
    section (magic included, up to DataEnd)."""

    def __init__(self, fh: Any) -> None:
        self.fh = fh
        self.pos = 0
        self.crc = 0

    def __call__(self, data: bytes) -> int:
        """Write ``data``; returns the offset it starts at."""
        start = self.pos
        self.fh.write(data)
        self.pos += len(data)
        self.crc = zlib.crc32(data, self.crc)
        return start


def _schemas_and_channels(
    streams: list[tuple[str, str, bytes, np.ndarray, Payloads]],
) -> tuple[dict[str, Schema], list[Channel], list[Any]]:
    """One schema record per message type, one channel per stream, and the records that
    ``Writer.register_*`` puts into the first chunk, in its order."""
    schemas: dict[str, Schema] = {}
    channels: list[Channel] = []
    chunk_prefix: list[Any] = []
    for topic, schema_name, schema_data, _, _ in streams:
        if schema_name not in schemas:
            schema = Schema(
                id=len(schemas) + 1, name=schema_name, encoding="protobuf", data=schema_data
            )
            schemas[schema_name] = schema
            chunk_prefix.append(schema)
        channel = Channel(
            id=len(channels) + 1,
            topic=topic,
            message_encoding="protobuf",
            schema_id=schemas[schema_name].id,
            metadata={},
        )
        channels.append(channel)
        chunk_prefix.append(channel)
    return schemas, channels, chunk_prefix


def _write_metadata_and_attachments(
    emit: _Emitter, meta: dict[str, str], atts: dict[str, bytes]
) -> tuple[list[MetadataIndex], list[AttachmentIndex]]:
    data = _records(Metadata(name=METADATA_NAME, metadata=meta))
    metadata_indexes = [MetadataIndex(offset=emit(data), length=len(data), name=METADATA_NAME)]
    attachment_indexes: list[AttachmentIndex] = []
    for name, blob in atts.items():
        media_type = _media_type(name)
        data = _records(
            Attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=blob)
        )
        attachment_indexes.append(
            AttachmentIndex(
                offset=emit(data),
                length=len(data),
                create_time=0,
                log_time=0,
                data_size=len(blob),
                name=name,
                media_type=media_type,
            )
        )
    return metadata_indexes, attachment_indexes


def _chunk_bodies(
    prefix: bytes,
    stream_major: memoryview,
    src: np.ndarray,
    sizes: np.ndarray,
    ends: np.ndarray,
    chunk_size: int,
) -> tuple[list[tuple[int, int, int, int]], list[bytes]]:
    """Chunk boundaries (start, stop, head, base) and uncompressed bodies of the file-order
    records: a chunk is closed after the first message whose end takes its records past
    ``chunk_size``, as the Writer does."""
    n = len(sizes)
    bounds: list[tuple[int, int, int, int]] = []
    bodies: list[bytes] = []
    start = 0
    while start < n:
        head = len(prefix) if start == 0 else 0
        base = int(ends[start - 1]) if start else 0
        last = int(np.searchsorted(ends, base + chunk_size - head, side="right"))
        stop = min(max(last + 1, start + 1), n)
        # Copy runs of records that are consecutive in stream_major in one slice each.
        src_c, size_c = src[start:stop], sizes[start:stop]
        breaks = np.flatnonzero(src_c[1:] != src_c[:-1] + size_c[:-1]) + 1
        lo = src_c[np.concatenate(([0], breaks))]
        last = np.concatenate((breaks, [stop - start])) - 1
        hi = src_c[last] + size_c[last]
        body = b"".join([stream_major[a:b] for a, b in zip(lo.tolist(), hi.tolist())])
        bodies.append(prefix + body if head else body)
        bounds.append((start, stop, head, base))
        start = stop
    return bounds, bodies


def _write_chunks(
    emit: _Emitter,
    bounds: list[tuple[int, int, int, int]],
    bodies: list[bytes],
    sizes: np.ndarray,
    ends: np.ndarray,
    channel_of: np.ndarray,
    log_times: np.ndarray,
) -> list[ChunkIndex]:
    """Compress the chunks (in parallel: zstd and lz4 release the GIL, and the output does not
    depend on it) and write each followed by its MessageIndex records."""
    if len(bodies) > 1:
        with ThreadPoolExecutor(min(len(bodies), os.cpu_count() or 1)) as pool:
            packed = list(pool.map(_compress, bodies))
    else:
        packed = [_compress(b) for b in bodies]
    chunk_indexes: list[ChunkIndex] = []
    for (start, stop, head, base), chunk_data, (compression, compressed) in zip(
        bounds, bodies, packed
    ):
        t_chunk = log_times[start:stop]
        t_first, t_last = int(t_chunk.min()), int(t_chunk.max())
        chunk = _records(
            Chunk(
                compression=compression,
                data=compressed,
                message_start_time=t_first,
                message_end_time=t_last,
                uncompressed_crc=zlib.crc32(chunk_data),
                uncompressed_size=len(chunk_data),
            )
        )
        chunk_start = emit(chunk)

        offsets = head + (ends[start:stop] - sizes[start:stop]) - base
        ch_chunk = channel_of[start:stop]
        index_offsets: dict[int, int] = {}
        index_parts: list[bytes] = []
        index_length = 0
        for cid in _first_seen(ch_chunk):
            sel = ch_chunk == cid
            index_offsets[cid] = emit.pos + index_length
            index_parts.append(_message_index(cid, t_chunk[sel], offsets[sel]))
            index_length += len(index_parts[-1])
        emit(b"".join(index_parts))
        chunk_indexes.append(
            ChunkIndex(
                message_start_time=t_first,
                message_end_time=t_last,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk),
                message_index_offsets=index_offsets,
                message_index_length=index_length,
                compression=compression,
                compressed_size=len(compressed),
                uncompressed_size=len(chunk_data),
            )
        )
    return chunk_indexes


def _write_summary(emit: _Emitter, groups: list[tuple[int, list[Any]]]) -> None:
    """The summary section (the record groups and their offsets), the footer with the
    summary's CRC, and the closing magic."""
    summary_start = emit.pos
    summary_parts: list[bytes] = []
    summary_offsets: list[SummaryOffset] = []
    length = 0
    for opcode, group in groups:
        data = _records(*group)
        summary_offsets.append(
            SummaryOffset(
                group_opcode=opcode, group_start=summary_start + length, group_length=len(data)
            )
        )
        summary_parts.append(data)
        length += len(data)
    summary_offset_start = summary_start + length
    summary_parts.append(_records(*summary_offsets))
    summary = b"".join(summary_parts)
    footer_head = struct.pack(
        "<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start
    )
    summary_crc = zlib.crc32(footer_head, zlib.crc32(summary))
    emit(summary)
    emit(
        _records(
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=summary_crc,
            )
        )
    )
    emit(_MAGIC)


def _write_mcap(
    fh: Any,
    streams: list[tuple[str, str, bytes, np.ndarray, Payloads]],
    meta: dict[str, str],
    atts: dict[str, bytes],
    t_all: np.ndarray,
    ch_all: np.ndarray,
    order: np.ndarray,
    chunk_size: int,
) -> None:
    """Write the file in exactly the layout (and bytes) of ``mcap.writer.Writer`` with its
    defaults and ``enable_data_crcs=True``, messages added one by one in ``order``: header,
    metadata, attachments, chunks (the first also holds the schema and channel records) each
    followed by its MessageIndex records, DataEnd with the data section's CRC, then the
    summary (schemas, channels, statistics, chunk / attachment / metadata indexes, summary
    offsets), footer with summary CRC.

    Only the Message records are framed here, in bulk from numpy (the library's per-message
    path costs ~6 us a message); the few other records use the library's record classes.
    """
    emit = _Emitter(fh)
    emit(_MAGIC)
    emit(_records(Header(profile="", library=LIBRARY)))
    schemas, channels, chunk_prefix = _schemas_and_channels(streams)
    metadata_indexes, attachment_indexes = _write_metadata_and_attachments(emit, meta, atts)

    # Message records of each channel in row order, one after the other (stream-major); the
    # file order interleaves runs of consecutive records of one channel.
    built = [_message_records(ch.id, st[3], st[4]) for ch, st in zip(channels, streams)]
    stream_major = memoryview(b"".join([b for b, _ in built]))
    stream_sizes = np.concatenate([z for _, z in built])
    n = len(order)
    sizes = stream_sizes[order]
    src = (np.cumsum(stream_sizes) - stream_sizes)[order]  # start of each record in stream_major
    ends = np.cumsum(sizes)  # end of each record in the file-order concatenation
    channel_of = np.array([c.id for c in channels], np.uint16)[ch_all[order]]
    log_times = t_all[order].astype(np.uint64)

    bounds, bodies = _chunk_bodies(
        _records(*chunk_prefix), stream_major, src, sizes, ends, chunk_size
    )
    chunk_indexes = _write_chunks(emit, bounds, bodies, sizes, ends, channel_of, log_times)
    emit(_records(DataEnd(data_section_crc=emit.crc)))

    statistics = Statistics(
        message_count=n,
        schema_count=len(schemas),
        channel_count=len(channels),
        attachment_count=len(attachment_indexes),
        metadata_count=len(metadata_indexes),
        chunk_count=len(chunk_indexes),
        message_start_time=int(log_times.min()) if n else 0,
        message_end_time=int(log_times.max()) if n else 0,
        channel_message_counts={
            cid: int(np.count_nonzero(channel_of == cid)) for cid in _first_seen(channel_of)
        },
    )
    _write_summary(
        emit,
        [
            (Opcode.SCHEMA, list(schemas.values())),
            (Opcode.CHANNEL, list(channels)),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, list(chunk_indexes)),
            (Opcode.ATTACHMENT_INDEX, list(attachment_indexes)),
            (Opcode.METADATA_INDEX, list(metadata_indexes)),
        ],
    )


def write_recording(
    path: str | os.PathLike[str],
    *,
    boom: Mapping[str, Any],
    observer: Mapping[str, Any] | None = None,
    tf: Sequence[Any] | None = None,
    metadata: Mapping[str, Any] | None = None,
    attachments: Mapping[str, bytes] | None = None,
    chunk_size: int = 1024 * 1024,
) -> Path:
    """Write one run to ``path`` (an ``.mcap``) atomically; return the final path.

    ``boom``/``observer`` need every field of ``BOOM_FIELDS``/``OBSERVER_FIELDS`` as 1-D arrays
    of one length, ``t_s`` non-decreasing and >= 0. ``tf`` is ``(t_s, body_names, pos (T,B,3),
    quat_wxyz (T,B,4))``. ``metadata`` is stored as the ``scenario`` record (non-str values are
    JSON-encoded); ``attachments`` maps file name to bytes (media type from the extension).
    Raises ValueError naming the offending field; on any error no file is left behind.
    """
    final = Path(path)

    # Validate and encode everything before touching the file system.
    boom_cols = _validate_columns("boom", _BOOM_SPEC, boom)
    streams: list[tuple[str, str, bytes, np.ndarray, Payloads]] = [
        (
            BOOM_TOPIC,
            "skidsteer.BoomState",
            _SKIDSTEER_SCHEMA,
            _t_ns(boom_cols["t_s"], "boom"),
            _encode_rows(_BOOM_SPEC, boom_cols, BoomState),
        )
    ]
    if observer is not None:
        obs_cols = _validate_columns("observer", _OBSERVER_SPEC, observer)
        streams.append(
            (
                OBSERVER_TOPIC,
                "skidsteer.ObserverState",
                _SKIDSTEER_SCHEMA,
                _t_ns(obs_cols["t_s"], "observer"),
                _encode_rows(_OBSERVER_SPEC, obs_cols, ObserverState),
            )
        )
    if tf is not None:
        tf_t, tf_names, tf_pos, tf_quat = _validate_tf(tf)
        tf_ns = _t_ns(tf_t, "tf")
        streams.append(
            (
                TF_TOPIC,
                "foxglove.FrameTransforms",
                _TF_SCHEMA,
                tf_ns,
                _encode_tf(tf_ns, tf_names, tf_pos, tf_quat),
            )
        )
    meta = _metadata_strings(metadata or {})
    atts = dict(sorted((attachments or {}).items()))
    for name, data in atts.items():
        if not isinstance(data, bytes | bytearray | memoryview):
            raise TypeError(f"attachment {name!r} must be bytes, got {type(data).__name__}")

    # Merge all channels into one time-ordered sequence; ties broken by channel order, then row.
    t_all = np.concatenate([s[3] for s in streams])
    ch_all = np.concatenate([np.full(len(s[3]), i, np.int64) for i, s in enumerate(streams)])
    row_all = np.concatenate([np.arange(len(s[3]), dtype=np.int64) for s in streams])
    order = np.lexsort((row_all, ch_all, t_all))

    partial = partial_name(final, keep_suffix=False)
    try:
        with open(partial, "wb") as fh:
            _write_mcap(fh, streams, meta, atts, t_all, ch_all, order, chunk_size)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(partial, final)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    _fsync_dir(final.parent)
    return final


# --------------------------------------------------------------------------------------------
# Reading


def _repeated(field: Any) -> bool:
    # protobuf 6 has is_repeated; earlier releases only the label
    if hasattr(field, "is_repeated"):
        return bool(field.is_repeated)
    return field.label == field.LABEL_REPEATED


def _columns_from_messages(msg_type: type[Any], messages: list[Any]) -> dict[str, np.ndarray]:
    """One array per field of the file's own schema (so older/newer field sets still read)."""
    cpp = descriptor_pb2.FieldDescriptorProto
    dtypes = {cpp.TYPE_DOUBLE: np.float64, cpp.TYPE_INT32: np.int32, cpp.TYPE_BOOL: np.bool_}
    out: dict[str, np.ndarray] = {}
    for fd in msg_type.DESCRIPTOR.fields:
        name = fd.name
        out[name] = np.fromiter(
            (getattr(m, name) for m in messages),
            dtype=dtypes.get(fd.type, np.float64),
            count=len(messages),
        )
    return out


_FOOTER = struct.Struct("<BQQQI")  # opcode, length 20, summary start, offsets start, CRC


def verify_checksums(path: str | os.PathLike[str]) -> None:
    """Raise ValueError naming ``path`` if its bytes fail a checksum that MCAP provides but
    mcap's reader does not check: the footer's over the summary section (schemas, channels,
    indexes: a flipped bit there renames fields or loses a channel silently), the data
    section's (which guards the metadata record), and each attachment's. A file with no
    footer, or one written without a summary CRC, is left to the reader, which names what is
    wrong with it."""
    damaged = f"{path}: damaged recording"
    size = os.stat(path).st_size
    if size < 2 * len(_MAGIC) + _FOOTER.size:  # mcap's reader would seek before byte 0
        raise ValueError(f"{path}: not a readable MCAP recording ({size} bytes, too short)")
    with open(path, "rb") as fh:
        fh.seek(size - _FOOTER.size - len(_MAGIC))
        tail = fh.read()
        if tail[_FOOTER.size :] != _MAGIC or tail[0] != 0x02:
            return
        _, length, start, offsets_start, crc = _FOOTER.unpack(tail[: _FOOTER.size])
        footer_at = size - len(tail)
        if length != 20 or crc == 0:
            return
        if not len(_MAGIC) <= start <= offsets_start <= footer_at:
            raise ValueError(f"{damaged} (the footer points outside the file)")
        fh.seek(start)
        summary = fh.read(footer_at - start)
        if zlib.crc32(tail[: _FOOTER.size - 4], zlib.crc32(summary)) != crc:
            raise ValueError(f"{damaged} (the summary section fails its CRC)")
        data_end = start - 13  # DataEnd closes the data section: opcode, length 4, CRC
        fh.seek(max(data_end, 0))
        record = fh.read(13)
        if data_end < len(_MAGIC) or record[:9] != b"\x0f" + struct.pack("<Q", 4):
            raise ValueError(f"{damaged} (no data-end record before the summary)")
        stored = struct.unpack_from("<I", record, 9)[0]
        if stored:  # 0: written without a data-section CRC (mcap's default)
            fh.seek(0)
            crc, left = 0, data_end
            while left:
                block = fh.read(min(left, 1 << 20))
                crc, left = zlib.crc32(block, crc), left - len(block) if block else 0
            if crc != stored:
                raise ValueError(f"{damaged} (the data section fails its CRC)")
        pos = 0
        while pos + 9 <= len(summary):  # the summary is intact: its offsets can be trusted
            opcode, n = struct.unpack_from("<BQ", summary, pos)
            body = summary[pos + 9 : pos + 9 + n]
            pos += 9 + n
            if opcode not in (0x0A, 0x0D) or len(body) < 16:  # attachment, metadata index
                continue
            offset, rec_len = struct.unpack_from("<QQ", body)
            if not 9 <= rec_len or offset + rec_len > start:
                raise ValueError(f"{damaged} (an index points outside the data section)")
            fh.seek(offset)
            record = fh.read(rec_len)
            want = 0x09 if opcode == 0x0A else 0x0C
            if record[0] != want or struct.unpack_from("<Q", record, 1)[0] != rec_len - 9:
                raise ValueError(f"{damaged} (a record's length differs from its index)")
            stored = struct.unpack_from("<I", record, rec_len - 4)[0] if want == 0x09 else 0
            if stored and zlib.crc32(record[9:-4]) != stored:
                raise ValueError(f"{damaged} (an attachment fails its CRC)")


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording written by :func:`write_recording` with mcap's own reader, every CRC
    checked (:func:`verify_checksums`, then each chunk's); a file that is not a complete,
    intact MCAP recording raises ValueError naming it (a damaged file is refused, not decoded
    into numbers)."""
    verify_checksums(path)
    try:
        return _read_recording(path)
    except CRCValidationError as exc:
        raise ValueError(f"{path}: damaged recording (a chunk fails its CRC: {exc})") from None
    except (
        McapError,
        struct.error,
        EOFError,
        DecodeError,
        UnicodeDecodeError,
        OverflowError,
        zstandard.ZstdError,
    ) as exc:
        raise ValueError(
            f"{path}: not a readable MCAP recording ({type(exc).__name__}: {exc})"
        ) from None


def _read_recording(path: str | os.PathLike[str]) -> Recording:
    decoders = DecoderFactory()
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[decoders])
        summary = reader.get_summary()
        if summary is None:
            raise ValueError(f"{path}: MCAP file has no summary section (not finished?)")
        topics = {ch.topic: ch for ch in summary.channels.values()}
        if BOOM_TOPIC not in topics:
            raise ValueError(f"{path}: no {BOOM_TOPIC} channel; channels: {sorted(topics)}")

        def decoder_for(topic: str) -> tuple[type[Any], Any]:
            schema = summary.schemas.get(topics[topic].schema_id)
            if schema is None:
                raise ValueError(f"{path}: {topic} names a schema the file does not hold")
            try:
                decode = decoders.decoder_for(topics[topic].message_encoding, schema)
            except (TypeError, KeyError) as exc:  # protobuf cannot build the schema
                raise ValueError(f"{path}: the schema of {topic} is unreadable ({exc})") from None
            if decode is None:
                raise ValueError(f"{path}: cannot decode {topic} ({schema.name})")
            return type(decode(b"")), decode

        decoded: dict[str, list[Any]] = {}
        log_times: dict[str, list[int]] = {}
        for topic in (BOOM_TOPIC, OBSERVER_TOPIC, TF_TOPIC):
            if topic not in topics:
                continue
            msg_type, decode = decoder_for(topic)
            msgs: list[Any] = []
            times: list[int] = []
            # File order: written in time order, and keeps rows with equal times in row order.
            for _, _, message in reader.iter_messages(topics=[topic], log_time_order=False):
                msgs.append(decode(message.data))
                times.append(message.log_time)
            decoded[topic] = [msg_type, msgs]
            log_times[topic] = times

        metadata: dict[str, str] = {}
        for record in reader.iter_metadata():
            if record.name == METADATA_NAME:
                metadata = dict(record.metadata)
        attachments: dict[str, bytes] = {}
        media_types: dict[str, str] = {}
        for att in reader.iter_attachments():
            attachments[att.name] = bytes(att.data)
            media_types[att.name] = att.media_type

    descriptor = decoded[BOOM_TOPIC][0].DESCRIPTOR
    scalar = {f.name for f in descriptor.fields if not f.is_repeated and f.message_type is None}
    missing = [f for f in REQUIRED_BOOM_FIELDS if f not in scalar]
    if missing:
        schema = descriptor.full_name
        raise ValueError(
            f"{path}: {BOOM_TOPIC} has schema {schema} without the fields {missing} "
            "(a recording of another tool?)"
        )
    boom = _columns_from_messages(*decoded[BOOM_TOPIC])
    observer = (
        _columns_from_messages(*decoded[OBSERVER_TOPIC]) if OBSERVER_TOPIC in decoded else None
    )
    tf: TfArrays | None = None
    if TF_TOPIC in decoded:
        tf = _tf_from_messages(decoded[TF_TOPIC][1], log_times[TF_TOPIC])
    return Recording(boom, observer, tf, metadata, attachments, media_types)


def _tf_from_messages(msgs: list[Any], log_times: list[int]) -> TfArrays:
    names = [tr.child_frame_id for tr in msgs[0].transforms] if msgs else []
    n_t, n_b = len(msgs), len(names)
    pos = np.empty((n_t, n_b, 3))
    quat = np.empty((n_t, n_b, 4))
    for k, msg in enumerate(msgs):
        if [tr.child_frame_id for tr in msg.transforms] != names:
            raise ValueError(f"/tf message {k} has a different set of bodies than message 0")
        for j, tr in enumerate(msg.transforms):
            t, r = tr.translation, tr.rotation
            pos[k, j] = (t.x, t.y, t.z)
            quat[k, j] = (r.w, r.x, r.y, r.z)  # foxglove xyzw -> MuJoCo wxyz
    return np.asarray(log_times, dtype=np.int64) / 1e9, names, pos, quat
