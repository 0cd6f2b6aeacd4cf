"""MCAP recording of one simulation run (DESIGN.md section 7).

A recording holds three protobuf channels, a ``scenario`` metadata record and attachments:

- ``/boom/state``     ``skidsteer.BoomState``       every logging sample (fields: ``BOOM_FIELDS``)
- ``/observer/state`` ``skidsteer.ObserverState``   every observer step (``OBSERVER_FIELDS``)
- ``/tf``             ``foxglove.FrameTransforms``  body poses, parent frame ``"world"``
- metadata ``scenario`` (str -> str), attachments such as ``skidsteer.xml`` (the MJCF)

log_time = publish_time = simulation time in integer nanoseconds, ``round(t_s * 1e9)``; the
``sequence`` field is the row index within the channel. Files are deterministic (no wall-clock
time or random value is written; the header's library string is fixed), so the same inputs give
the same bytes. Writing is crash-safe: ``NAME.partial`` is written, finished, fsynced and then
renamed over ``NAME``; on any error the partial file is removed and nothing else is touched.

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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import mcap.writer as _mcap_writer
import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set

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

FieldKind = Literal["double", "int32", "bool"]

# Field order is the protobuf field-number order (1, 2, ...): append new fields at the end so
# old recordings stay readable.
_BOOM_SPEC: tuple[tuple[str, FieldKind], ...] = (
    ("t_s", "double"),
    ("phi_rad", "double"),
    ("x_m", "double"),
    ("v_mps", "double"),
    ("p_a_pa", "double"),
    ("p_b_pa", "double"),
    ("dp_pa", "double"),
    ("p_charge_pa", "double"),
    ("disp_m3", "double"),
    ("disp_cmd_m3", "double"),
    ("operator_cmd", "double"),
    ("quadrant", "int32"),
    ("load_force_n", "double"),
    ("m_eq_kg", "double"),
    ("friction_n", "double"),
    ("cylinder_force_n", "double"),
    ("charge_flow_m3_s", "double"),
)
_OBSERVER_SPEC: tuple[tuple[str, FieldKind], ...] = (
    ("t_s", "double"),
    ("dp_hat_pa", "double"),
    ("dp_pred_pa", "double"),
    ("horizon_s", "double"),
    ("load_force_hat_n", "double"),
    ("alarm", "bool"),
    ("dp_pred_constant_pa", "double"),
    ("dp_pred_extrapolated_pa", "double"),
    ("alarm_constant", "bool"),
    ("alarm_extrapolated", "bool"),
)
BOOM_FIELDS: tuple[str, ...] = tuple(name for name, _ in _BOOM_SPEC)
OBSERVER_FIELDS: tuple[str, ...] = tuple(name for name, _ in _OBSERVER_SPEC)

BOOM_TOPIC = "/boom/state"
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


# (t_s (T,), body names, pos (T, B, 3), quat_wxyz (T, B, 4))
TfArrays = tuple[np.ndarray, list[str], np.ndarray, np.ndarray]


def _build_file() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(
        name=PROTO_FILE_NAME, package="skidsteer", syntax="proto3"
    )
    for msg_name, spec in (("BoomState", _BOOM_SPEC), ("ObserverState", _OBSERVER_SPEC)):
        msg = fdp.message_type.add(name=msg_name)
        for number, (name, kind) in enumerate(spec, start=1):
            msg.field.add(
                name=name,
                number=number,
                type=_PB_TYPE[kind],
                label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
                json_name=name,
            )
    return fdp


_FILE_PROTO = _build_file()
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
) -> list[bytes]:
    """Serialise every row to protobuf bytes, vectorised through one numpy record array.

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
    size = records.dtype.itemsize
    buf = records.tobytes()
    return [buf[i : i + size] for i in range(0, n * size, size)]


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
    partial = final.with_name(final.name + ".partial")

    # Validate and encode everything before touching the file system.
    boom_cols = _validate_columns("boom", _BOOM_SPEC, boom)
    streams: list[tuple[str, str, bytes, np.ndarray, list[bytes]]] = [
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
    payloads = [row for s in streams for row in s[4]]

    try:
        with open(partial, "wb") as fh:
            writer = Writer(fh, chunk_size=chunk_size, compression=_COMPRESSION)
            writer.start(profile="", library=LIBRARY)
            schema_ids: dict[str, int] = {}
            channel_ids: list[int] = []
            for topic, schema_name, schema_data, _, _ in streams:
                if schema_name not in schema_ids:  # one schema record per message type
                    schema_ids[schema_name] = writer.register_schema(
                        name=schema_name, encoding="protobuf", data=schema_data
                    )
                channel_ids.append(
                    writer.register_channel(
                        topic=topic, message_encoding="protobuf", schema_id=schema_ids[schema_name]
                    )
                )
            writer.add_metadata(METADATA_NAME, meta)
            for name, data in atts.items():
                writer.add_attachment(
                    create_time=0, log_time=0, name=name, media_type=_media_type(name), data=data
                )
            add = writer.add_message
            ch_ids = [channel_ids[c] for c in ch_all.tolist()]
            t_list = t_all.tolist()
            row_list = row_all.tolist()
            for k in order.tolist():
                t = t_list[k]
                add(ch_ids[k], t, payloads[k], t, row_list[k] & 0xFFFFFFFF)
            writer.finish()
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


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording written by :func:`write_recording` with mcap's own reader."""
    decoders = DecoderFactory()
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[decoders])
        summary = reader.get_summary()
        if summary is None:
            raise ValueError(f"{path}: MCAP file has no summary section (not finished?)")
        topics = {ch.topic: ch for ch in summary.channels.values()}
        if BOOM_TOPIC not in topics:
            raise ValueError(f"{path}: no {BOOM_TOPIC} channel; channels: {sorted(topics)}")

        def decoder_for(topic: str) -> tuple[type[Any], Any]:
            schema = summary.schemas[topics[topic].schema_id]
            decode = decoders.decoder_for(topics[topic].message_encoding, schema)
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
