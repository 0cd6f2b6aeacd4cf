"""Tests of the MCAP recording contract (DESIGN.md section 7) in skidsteer/records/recording.py."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from skidsteer import signals
from skidsteer.records import recording as rec
from skidsteer.records.recording import (
    BOOM_FIELDS,
    OBSERVER_FIELDS,
    BoomState,
    read_recording,
    write_recording,
)

BODIES = ["frame", "boom", "bucket", "payload"]
BOOL_FIELDS = tuple(s.name for s in signals.channel("observer") if s.kind == "bool")
MJCF = b'<mujoco model="skidsteer"><worldbody/></mujoco>\n'


def make_run(
    duration_s: float = 2.0, seed: int = 0, n_bodies: int = 4
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], tuple[Any, ...]]:
    """Synthetic run: boom at 1 kHz, observer at 200 Hz, tf at 100 Hz (times coincide)."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * 1000))
    boom = {f: rng.normal(scale=1e5, size=n) for f in BOOM_FIELDS}
    boom["t_s"] = np.arange(n) * 1e-3
    boom["quadrant"] = rng.integers(1, 5, size=n)
    # Values a lossy path would change: NaN, -0.0, subnormal, huge.
    boom["friction_n"][:4] = [np.nan, -0.0, 5e-324, 1e308]
    no = n // 5
    obs = {f: rng.normal(scale=1e5, size=no) for f in OBSERVER_FIELDS}
    obs["t_s"] = np.arange(no) * 5e-3
    obs["horizon_s"] = np.full(no, 0.06)
    for f in BOOL_FIELDS:
        obs[f] = rng.random(no) > 0.5
    nt = n // 10
    pos = rng.normal(size=(nt, n_bodies, 3))
    quat = rng.normal(size=(nt, n_bodies, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    names = (BODIES * (1 + n_bodies // len(BODIES)))[:n_bodies]
    names = [f"{b}{i}" if i >= len(BODIES) else b for i, b in enumerate(names)]
    tf = (np.arange(nt) * 1e-2, names, pos, quat)
    return boom, obs, tf


METADATA = {
    "name": "lower-fast",
    "payload_kg": "0",
    "seed": "7",
    "params": {"beta_pa": 1.4e9, "V0_m3": [1e-4, 2e-4], "n": np.int64(3)},  # JSON-encoded
    "versions": "mujoco=4.0.0 numpy=2",
}


def write(path: Path, **overrides: Any) -> Path:
    boom, obs, tf = make_run()
    kwargs: dict[str, Any] = dict(
        boom=boom,
        observer=obs,
        tf=tf,
        metadata=METADATA,
        attachments={"skidsteer.xml": MJCF},
    )
    kwargs.update(overrides)
    return write_recording(path, **kwargs)


def leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


# --------------------------------------------------------------------------------------------
# Round trip


def test_round_trip_every_field(tmp_path: Path) -> None:
    boom, obs, tf = make_run()
    path = write_recording(
        tmp_path / "run.mcap",
        boom=boom,
        observer=obs,
        tf=tf,
        metadata=METADATA,
        attachments={"skidsteer.xml": MJCF},
    )
    assert path == tmp_path / "run.mcap"
    assert leftovers(tmp_path) == ["run.mcap"]
    r = read_recording(path)

    assert tuple(r.boom) == BOOM_FIELDS
    for f in BOOM_FIELDS:
        want = np.asarray(boom[f]).astype(r.boom[f].dtype)
        assert r.boom[f].dtype == (np.int32 if f == "quadrant" else np.float64), f
        # Bitwise equality: NaN, -0.0 and subnormals survive.
        assert r.boom[f].tobytes() == want.tobytes(), f
    assert np.signbit(r.boom["friction_n"][1])

    assert r.observer is not None
    assert tuple(r.observer) == OBSERVER_FIELDS
    for f in OBSERVER_FIELDS:
        assert r.observer[f].dtype == (np.bool_ if f in BOOL_FIELDS else np.float64), f
        np.testing.assert_array_equal(r.observer[f], obs[f], err_msg=f)

    assert r.tf is not None
    t_tf, names, pos, quat = r.tf
    assert names == tf[1]
    np.testing.assert_array_equal(t_tf, np.rint(tf[0] * 1e9) / 1e9)
    np.testing.assert_array_equal(pos, tf[2])
    np.testing.assert_array_equal(quat, tf[3])
    assert pos.shape == (len(tf[0]), 4, 3) and quat.shape == (len(tf[0]), 4, 4)

    assert r.metadata["name"] == "lower-fast"
    assert json.loads(r.metadata["params"]) == {"beta_pa": 1.4e9, "V0_m3": [1e-4, 2e-4], "n": 3}
    assert set(r.metadata) == set(METADATA)
    assert r.attachments == {"skidsteer.xml": MJCF}
    assert r.attachment_media_types == {"skidsteer.xml": "application/xml"}


def test_optional_channels_absent(tmp_path: Path) -> None:
    boom, _, _ = make_run(0.1)
    path = write_recording(tmp_path / "b.mcap", boom=boom, observer=None, tf=None)
    r = read_recording(path)
    assert r.observer is None and r.tf is None
    assert r.metadata == {} and r.attachments == {}
    np.testing.assert_array_equal(r.boom["p_a_pa"], boom["p_a_pa"])


def test_empty_boom_is_readable(tmp_path: Path) -> None:
    boom = {f: np.zeros(0) for f in BOOM_FIELDS}
    r = read_recording(write_recording(tmp_path / "e.mcap", boom=boom))
    assert tuple(r.boom) == BOOM_FIELDS
    assert all(v.shape == (0,) for v in r.boom.values())


def test_messages_in_time_order_with_channel_tie_break(tmp_path: Path) -> None:
    path = write(tmp_path / "run.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        ids = {ch.topic: ch.id for ch in reader.get_summary().channels.values()}
        order = [ids[rec.BOOM_TOPIC], ids[rec.OBSERVER_TOPIC], ids[rec.TF_TOPIC]]
        keys = []
        seq: dict[int, list[int]] = {}
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            assert msg.publish_time == msg.log_time
            keys.append((msg.log_time, order.index(channel.id)))
            seq.setdefault(channel.id, []).append(msg.sequence)
    assert keys == sorted(keys), "messages not in (time, channel order) order in the file"
    assert keys[0] == (0, 0) and keys[1] == (0, 1) and keys[2] == (0, 2)
    for s in seq.values():
        assert s == list(range(len(s)))  # sequence = row index within the channel


def test_log_time_is_rounded_sim_time(tmp_path: Path) -> None:
    boom, _, _ = make_run(0.5)
    boom["t_s"] = boom["t_s"] + 1e-10 * 0.6  # 0.06 ns above each ms: rounds to the ms
    path = write_recording(tmp_path / "t.mcap", boom=boom)
    with open(path, "rb") as fh:
        log_times = [m.log_time for _, _, m in make_reader(fh).iter_messages()]
    assert log_times == [round(t * 1e9) for t in boom["t_s"].tolist()]
    assert log_times[1] == 1_000_000


# --------------------------------------------------------------------------------------------
# Determinism


def test_byte_identical_for_identical_inputs(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = write(tmp_path / "a" / "run.mcap")
    time.sleep(1.1)  # a wall-clock time anywhere in the file would now differ
    reordered = dict(reversed(list(METADATA.items())))
    b = write(tmp_path / "b" / "other-name.mcap", metadata=reordered)
    assert a.read_bytes() == b.read_bytes()


def test_different_inputs_give_different_bytes(tmp_path: Path) -> None:
    boom, obs, tf = make_run()
    a = write(tmp_path / "a.mcap")
    boom["p_a_pa"][1000] += 1.0
    b = write(tmp_path / "b.mcap", boom=boom, observer=obs, tf=tf)
    assert a.read_bytes() != b.read_bytes()


def test_no_wall_clock_fields(tmp_path: Path) -> None:
    path = write(tmp_path / "run.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().library == rec.LIBRARY
        for att in reader.iter_attachments():
            assert att.create_time == 0 and att.log_time == 0


# --------------------------------------------------------------------------------------------
# Validation and crash safety


@pytest.mark.parametrize("missing", ["t_s", "quadrant", "charge_flow_m3_s", "p_charge_pa"])
def test_missing_boom_field_is_named(tmp_path: Path, missing: str) -> None:
    boom, _, _ = make_run(0.1)
    del boom[missing]
    with pytest.raises(ValueError, match=rf"boom: missing field\(s\) \['{missing}'\]"):
        write_recording(tmp_path / "run.mcap", boom=boom)
    assert leftovers(tmp_path) == []


def test_length_mismatch_is_named_and_leaves_no_file(tmp_path: Path) -> None:
    boom, obs, tf = make_run(0.1)
    boom["p_b_pa"] = boom["p_b_pa"][:-1]
    with pytest.raises(ValueError, match=r"boom: field 'p_b_pa' has length 99, expected 100"):
        write_recording(tmp_path / "run.mcap", boom=boom, observer=obs, tf=tf)
    assert leftovers(tmp_path) == []


def test_observer_field_errors_are_named(tmp_path: Path) -> None:
    boom, obs, _ = make_run(0.1)
    del obs["dp_meas_pa"]
    with pytest.raises(ValueError, match=r"observer: missing field\(s\) \['dp_meas_pa'\]"):
        write_recording(tmp_path / "run.mcap", boom=boom, observer=obs)
    _, obs, _ = make_run(0.1)
    obs["alarm"] = np.full(len(obs["t_s"]), 2)
    with pytest.raises(ValueError, match=r"observer: field 'alarm' must be bool or 0/1"):
        write_recording(tmp_path / "run.mcap", boom=boom, observer=obs)
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda b: b.update(p_a=b["p_a_pa"]), r"unknown field\(s\) \['p_a'\]"),
        (lambda b: b.update(quadrant=b["quadrant"] + 0.5), r"'quadrant' must hold integer"),
        (lambda b: b.update(quadrant=b["quadrant"] * 2**40), r"'quadrant' is out of int32"),
        (lambda b: b.update(quadrant=b["quadrant"] * 1e30), r"'quadrant' is out of int32"),
        (lambda b: b.update(quadrant=b["quadrant"] > 2), r"'quadrant' must be integer"),
        (lambda b: b.update(x_m=b["x_m"].reshape(-1, 2)), r"'x_m' must be 1-D"),
        (lambda b: b.update(t_s=b["t_s"][::-1].copy()), r"t_s must be non-decreasing"),
        (lambda b: b.update(t_s=b["t_s"] - 1.0), r"t_s must be >= 0"),
        (lambda b: b["t_s"].__setitem__(3, np.nan), r"t_s contains non-finite"),
    ],
)
def test_bad_boom_input_rejected(tmp_path: Path, change: Any, message: str) -> None:
    boom, _, _ = make_run(0.1)
    change(boom)
    with pytest.raises(ValueError, match=message):
        write_recording(tmp_path / "run.mcap", boom=boom)
    assert leftovers(tmp_path) == []


def test_bad_tf_shape_rejected(tmp_path: Path) -> None:
    boom, _, (t, names, pos, quat) = make_run(0.1)
    with pytest.raises(ValueError, match=r"tf: quat_wxyz has shape"):
        write_recording(tmp_path / "run.mcap", boom=boom, tf=(t, names, pos, quat[..., :3]))
    with pytest.raises(ValueError, match=r"tf: pos has shape"):
        write_recording(tmp_path / "run.mcap", boom=boom, tf=(t, names[:3], pos, quat))
    assert leftovers(tmp_path) == []


class _FailingCompress:
    """Chunk compressor that fails at the second chunk, like a full disk would mid-write."""

    def __init__(self, directory: Path) -> None:
        self._directory = directory
        self._count = 0
        self.seen_partial: list[str] = []

    def __call__(self, data: bytes) -> tuple[str, bytes]:
        self._count += 1
        if self._count == 2:
            self.seen_partial = [p.name for p in self._directory.glob(".run.mcap.*.partial")]
            raise OSError("simulated failure mid-write")
        return _REAL_COMPRESS(data)


_REAL_COMPRESS = rec._compress
SMALL_CHUNKS = 64 * 1024  # several chunks for a 2 s run


def test_exception_mid_write_leaves_no_file(tmp_path: Path, monkeypatch: Any) -> None:
    failing = _FailingCompress(tmp_path)
    monkeypatch.setattr(rec, "_compress", failing)
    with pytest.raises(OSError, match="simulated failure mid-write"):
        write(tmp_path / "run.mcap", chunk_size=SMALL_CHUNKS)
    assert len(failing.seen_partial) == 1, "the failure should happen while a partial exists"
    assert leftovers(tmp_path) == []


def test_failed_overwrite_keeps_previous_file(tmp_path: Path, monkeypatch: Any) -> None:
    old = write(tmp_path / "run.mcap")
    before = old.read_bytes()
    monkeypatch.setattr(rec, "_compress", _FailingCompress(tmp_path))
    with pytest.raises(OSError):
        write(tmp_path / "run.mcap", chunk_size=SMALL_CHUNKS)
    assert leftovers(tmp_path) == ["run.mcap"]
    assert old.read_bytes() == before


def test_a_partial_of_another_writer_is_left_alone(tmp_path: Path) -> None:
    """A partial file that is not this writer's (a killed run's, or a live writer's) neither
    stops the write nor is touched by it."""
    other = tmp_path / ".run.mcap.abcdefgh.partial"
    other.write_bytes(b"another writer's bytes")
    write(tmp_path / "run.mcap")
    assert leftovers(tmp_path) == [".run.mcap.abcdefgh.partial", "run.mcap"]
    assert other.read_bytes() == b"another writer's bytes"
    read_recording(tmp_path / "run.mcap")


def test_the_partial_names_are_unique_and_the_mode_is_a_plain_files(tmp_path: Path) -> None:
    import stat

    from skidsteer.records.atomic import FILE_MODE, partial_name

    names = {partial_name(tmp_path / "run.mcap", keep_suffix=False) for _ in range(50)}
    assert len(names) == 50 and all(n.name.startswith(".run.mcap.") for n in names)
    assert all(n.name.endswith(".partial") for n in names)
    kept = partial_name(tmp_path / "fig.png")
    assert kept.suffix == ".png" and kept.name.startswith(".fig.")  # matplotlib reads the suffix
    assert stat.S_IMODE(write(tmp_path / "run.mcap").stat().st_mode) == FILE_MODE


_WRITER = """
import sys
import numpy as np
sys.path[:0] = [{root!r}, {tests!r}]
from test_recording import make_run, METADATA
from skidsteer.records.recording import write_recording
boom, obs, tf = make_run()
boom = {{k: np.tile(v, 8) if k != "t_s" else np.arange(8 * len(v)) * 1e-3 for k, v in boom.items()}}
meta = dict(METADATA, writer=sys.argv[2])
write_recording(sys.argv[1], boom=boom, metadata=meta, chunk_size=64 * 1024)
print("wrote", sys.argv[2])
"""


def test_two_writers_to_one_path_leave_one_complete_recording(tmp_path: Path) -> None:
    """Twenty times, two processes write the same path at once: the file is always one
    writer's complete recording (mcap's reader, every CRC checked), both report success
    truthfully (each did write a complete file; the later rename wins), nothing is left."""
    import subprocess
    import sys

    script = tmp_path / "writer.py"
    root = str(Path(__file__).resolve().parents[1])
    script.write_text(_WRITER.format(root=root, tests=str(Path(__file__).resolve().parent)))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    target = out_dir / "same.mcap"
    for attempt in range(20):
        procs = [
            subprocess.Popen(
                [sys.executable, str(script), str(target), f"{attempt}-{w}"],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for w in range(2)
        ]
        results = [p.communicate(timeout=120) + (p.returncode,) for p in procs]
        for out, err, code in results:
            assert code == 0 and out.startswith("wrote"), err[-2000:]
        got = read_recording(target)
        assert got.metadata["writer"] in (f"{attempt}-0", f"{attempt}-1")
        assert len(got.boom["t_s"]) == 8 * len(make_run()[0]["t_s"])
        assert leftovers(out_dir) == ["same.mcap"]


# --------------------------------------------------------------------------------------------
# The file as other readers see it


def test_mcap_reader_sees_contract(tmp_path: Path) -> None:
    path = write(tmp_path / "run.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        channels = {ch.topic: ch for ch in summary.channels.values()}
        assert set(channels) == {"/boom/state", "/observer/state", "/tf"}
        schema_names = {t: summary.schemas[ch.schema_id].name for t, ch in channels.items()}
        assert schema_names == {
            "/boom/state": "skidsteer.BoomState",
            "/observer/state": "skidsteer.ObserverState",
            "/tf": "foxglove.FrameTransforms",
        }
        for ch in channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "protobuf" and schema.encoding == "protobuf"
            fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
            assert fds.file
        # One schema record per message type.
        assert len(summary.schemas) == 3
        assert summary.statistics is not None
        counts = summary.statistics.channel_message_counts
        assert counts[channels["/boom/state"].id] == 2000
        assert counts[channels["/observer/state"].id] == 400
        assert counts[channels["/tf"].id] == 200
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}

        metas = list(reader.iter_metadata())
        assert [m.name for m in metas] == ["scenario"]
        assert metas[0].metadata["seed"] == "7"
        atts = list(reader.iter_attachments())
        assert [(a.name, a.media_type, bytes(a.data)) for a in atts] == [
            ("skidsteer.xml", "application/xml", MJCF)
        ]

        boom, _, tf = make_run()
        k = 0
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/boom/state"]):
            assert channel.topic == "/boom/state"
            assert msg.p_a_pa == boom["p_a_pa"][k] and msg.quadrant == boom["quadrant"][k]
            k += 1
        assert k == 2000
        _, _, _, tf_msg = next(reader.iter_decoded_messages(topics=["/tf"]))
    first = tf_msg.transforms[0]
    assert first.parent_frame_id == "world" and first.child_frame_id == "frame"
    q = tf[3][0, 0]  # MuJoCo wxyz
    assert (first.rotation.x, first.rotation.y, first.rotation.z, first.rotation.w) == (
        q[1],
        q[2],
        q[3],
        q[0],
    )
    assert first.translation.z == tf[2][0, 0, 2]


def _library_writer_bytes(path: Path, chunk_size: int, **overrides: Any) -> bytes:
    """The same run written message by message through mcap's own Writer, with the settings
    write_recording documents (the reference for the bulk chunk writer)."""
    from mcap.writer import Writer

    boom, obs, tf = make_run()
    kwargs: dict[str, Any] = dict(boom=boom, observer=obs, tf=tf)
    kwargs.update(overrides)
    streams = []
    boom_cols = rec._validate_columns("boom", rec._BOOM_SPEC, kwargs["boom"])
    streams.append(
        (
            "/boom/state",
            "skidsteer.BoomState",
            rec._SKIDSTEER_SCHEMA,
            boom_cols["t_s"],
            rec._encode_rows(rec._BOOM_SPEC, boom_cols, BoomState),
        )
    )
    if kwargs["observer"] is not None:
        cols = rec._validate_columns("observer", rec._OBSERVER_SPEC, kwargs["observer"])
        streams.append(
            (
                "/observer/state",
                "skidsteer.ObserverState",
                rec._SKIDSTEER_SCHEMA,
                cols["t_s"],
                rec._encode_rows(rec._OBSERVER_SPEC, cols, rec.ObserverState),
            )
        )
    if kwargs["tf"] is not None:
        t, names, pos, quat = rec._validate_tf(kwargs["tf"])
        t_ns = rec._t_ns(t, "tf")
        streams.append(
            (
                "/tf",
                "foxglove.FrameTransforms",
                rec._TF_SCHEMA,
                t,
                rec._encode_tf(t_ns, names, pos, quat),
            )
        )
    messages = []
    for c, (_, _, _, t_s, rows) in enumerate(streams):
        for r, (t, row) in enumerate(zip(rec._t_ns(t_s, "x").tolist(), rows, strict=True)):
            messages.append((t, c, r, bytes(row)))
    messages.sort(key=lambda m: m[:3])
    import mcap.writer

    zstd = getattr(mcap.writer, "zstandard", None)
    with open(path, "wb") as fh, pytest.MonkeyPatch.context() as mp:
        if zstd is not None:  # the level write_recording chooses, in mcap's own Writer
            mp.setattr(zstd, "compress", rec._zstd_compress)
        writer = Writer(
            fh, chunk_size=chunk_size, compression=rec._COMPRESSION, enable_data_crcs=True
        )
        writer.start(profile="", library=rec.LIBRARY)
        schema_ids: dict[str, int] = {}
        channel_ids = []
        for topic, schema_name, schema_data, _, _ in streams:
            if schema_name not in schema_ids:
                schema_ids[schema_name] = writer.register_schema(
                    name=schema_name, encoding="protobuf", data=schema_data
                )
            channel_ids.append(
                writer.register_channel(
                    topic=topic, message_encoding="protobuf", schema_id=schema_ids[schema_name]
                )
            )
        writer.add_metadata("scenario", rec._metadata_strings(METADATA))
        writer.add_attachment(
            create_time=0, log_time=0, name="skidsteer.xml", media_type="application/xml", data=MJCF
        )
        for t, c, r, data in messages:
            writer.add_message(channel_ids[c], t, data, t, r)
        writer.finish()
    return path.read_bytes()


@pytest.mark.parametrize("chunk_size", [1024 * 1024, SMALL_CHUNKS, 1000, 1])
def test_same_bytes_as_mcap_writer(tmp_path: Path, chunk_size: int) -> None:
    """The bulk chunk writer reproduces mcap's Writer byte for byte, chunk splits included."""
    ours = write(tmp_path / "ours.mcap", chunk_size=chunk_size).read_bytes()
    assert ours == _library_writer_bytes(tmp_path / "lib.mcap", chunk_size)


@pytest.mark.parametrize(
    "overrides",
    [
        dict(observer=None, tf=None),
        dict(tf=None),
        dict(boom={f: np.zeros(0) for f in BOOM_FIELDS}, observer=None, tf=None),
    ],
)
def test_same_bytes_as_mcap_writer_subsets(tmp_path: Path, overrides: dict[str, Any]) -> None:
    ours = write(tmp_path / "ours.mcap", chunk_size=SMALL_CHUNKS, **overrides).read_bytes()
    assert ours == _library_writer_bytes(tmp_path / "lib.mcap", SMALL_CHUNKS, **overrides)


def test_int32_fallback_same_bytes_as_mcap_writer(tmp_path: Path) -> None:
    """Rows of different sizes (mixed varint widths) take the per-row path; same bytes."""
    boom, _, _ = make_run()
    boom["quadrant"] = np.resize(np.array([-1, 2, 300, 4]), boom["t_s"].size)
    ours = write(tmp_path / "ours.mcap", boom=boom, chunk_size=SMALL_CHUNKS).read_bytes()
    assert ours == _library_writer_bytes(tmp_path / "lib.mcap", SMALL_CHUNKS, boom=boom)


@pytest.mark.parametrize("chunk_size", [1024 * 1024, SMALL_CHUNKS])
def test_mcap_indexed_and_streaming_readers(tmp_path: Path, chunk_size: int) -> None:
    """mcap's indexed reader (summary, chunk and message indexes) and its streaming reader
    (every record's framing, chunk and summary CRCs) both see the whole file."""
    from mcap import records as r
    from mcap.opcode import Opcode
    from mcap.stream_reader import StreamReader

    path = write(tmp_path / "run.mcap", chunk_size=chunk_size)
    boom, obs, tf = make_run()
    n_msgs = boom["t_s"].size + obs["t_s"].size + tf[0].size
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        indexed = [(ch.topic, m.log_time, m.sequence) for _, ch, m in reader.iter_messages()]
        unordered = [
            (ch.topic, m.log_time, m.sequence)
            for _, ch, m in reader.iter_messages(log_time_order=False)
        ]
        assert len(indexed) == n_msgs == summary.statistics.message_count
        assert [m[1] for m in indexed] == sorted(m[1] for m in indexed)
        assert sorted(unordered) == sorted(indexed)
        n_chunks = summary.statistics.chunk_count
        assert n_chunks == len(summary.chunk_indexes)
        if chunk_size == SMALL_CHUNKS:
            assert n_chunks > 3
        # Each chunk index points at a chunk record and at one MessageIndex per channel.
        data = path.read_bytes()
        for ci in summary.chunk_indexes:
            assert data[ci.chunk_start_offset] == Opcode.CHUNK
            for offset in ci.message_index_offsets.values():
                assert data[offset] == Opcode.MESSAGE_INDEX
    with open(path, "rb") as fh:  # chunks broken up into their records, CRCs checked
        records = list(StreamReader(fh, skip_magic=False, validate_crcs=True).records)
    with open(path, "rb") as fh:  # chunks as records
        top_level = [
            type(x).__name__ for x in StreamReader(fh, emit_chunks=True, validate_crcs=True).records
        ]
    kinds = [type(x).__name__ for x in records]
    assert kinds[0] == "Header" and kinds[-1] == "Footer"
    messages = [x for x in records if isinstance(x, r.Message)]
    assert len(messages) == n_msgs
    streamed = sorted(
        (summary.channels[m.channel_id].topic, m.log_time, m.sequence) for m in messages
    )
    assert streamed == sorted(indexed)
    # File order: time order, ties by channel order, then row.
    assert [(m.log_time) for m in messages] == sorted(m.log_time for m in messages)
    assert top_level.count("Chunk") == n_chunks
    assert kinds.count("MessageIndex") == sum(
        len(ci.message_index_offsets) for ci in summary.chunk_indexes
    )
    assert kinds.count("ChunkIndex") == n_chunks and kinds.count("DataEnd") == 1
    assert kinds.count("Statistics") == 1 and kinds.count("SummaryOffset") == 6


def test_fast_encoding_is_valid_protobuf() -> None:
    """The vectorised encoder writes every field; protobuf must parse it to the same values and,
    without zero values (which protobuf omits), to the same bytes."""
    rng = np.random.default_rng(3)
    cols = {f: rng.uniform(1.0, 2.0, size=50) for f in BOOM_FIELDS}
    cols["quadrant"] = rng.integers(1, 5, size=50)
    checked = rec._validate_columns("boom", rec._BOOM_SPEC, cols)
    rows = rec._encode_rows(rec._BOOM_SPEC, checked, BoomState)
    assert isinstance(rows, np.ndarray) and rows.shape[0] == 50  # the fixed-size fast path
    for k, row in enumerate(r.tobytes() for r in rows):
        msg = BoomState.FromString(row)
        expected = BoomState(**{f: checked[f][k].item() for f in BOOM_FIELDS})
        assert msg == expected
        assert row == expected.SerializeToString()


@pytest.mark.parametrize("quadrants", [[-1, 2, 3, 4], [0, 200, 1, 1], [2**31 - 1, -(2**31), 5, 0]])
def test_int32_fallback_for_mixed_varint_widths(tmp_path: Path, quadrants: list[int]) -> None:
    boom, _, _ = make_run(0.004)
    boom["quadrant"] = np.array(quadrants)
    r = read_recording(write_recording(tmp_path / "q.mcap", boom=boom))
    assert r.boom["quadrant"].tolist() == quadrants
    np.testing.assert_array_equal(r.boom["dp_pa"], boom["dp_pa"])


# --------------------------------------------------------------------------------------------
# Rerun


def _rerun_struct_columns(chunks: list[Any], entity: str, component: str) -> Any:
    """Concatenate the protobuf struct column of an entity over chunks, in log-time order."""
    import pyarrow as pa

    times, structs = [], []
    for chunk in chunks:
        if chunk.is_static or chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        structs.append(batch.column(component).flatten())
        times.append(batch.column("message_log_time").cast(pa.int64()).to_numpy())
    assert structs, f"rerun produced no {entity} {component} data"
    order = np.argsort(np.concatenate(times), kind="stable")
    return pa.concat_arrays(structs).take(pa.array(order)), np.sort(np.concatenate(times))


def _check_rerun_boom(chunks: list[Any]) -> None:
    import pyarrow as pa

    boom, obs, _ = make_run()
    struct, t_ns = _rerun_struct_columns(chunks, "/boom/state", "skidsteer.BoomState:message")
    assert [f.name for f in struct.type] == list(BOOM_FIELDS)
    assert struct.type.field("quadrant").type == pa.int32()
    assert struct.type.field("p_a_pa").type == pa.float64()
    np.testing.assert_array_equal(t_ns, np.rint(boom["t_s"] * 1e9).astype(np.int64))
    for f in BOOM_FIELDS:
        np.testing.assert_array_equal(struct.field(f).to_numpy(), boom[f], err_msg=f)
    obs_struct, _ = _rerun_struct_columns(
        chunks, "/observer/state", "skidsteer.ObserverState:message"
    )
    assert [f.name for f in obs_struct.type] == list(OBSERVER_FIELDS)
    assert obs_struct.type.field("alarm").type == pa.bool_()
    np.testing.assert_array_equal(obs_struct.field("dp_pred_pa").to_numpy(), obs["dp_pred_pa"])
    tf_components = {
        name
        for c in chunks
        if c.entity_path == "/tf" and not c.is_static
        for name in c.to_record_batch().schema.names
    }
    assert {"Transform3D:translation", "Transform3D:quaternion"} <= tf_components


def test_rerun_reads_recording_headless(tmp_path: Path) -> None:
    rr = pytest.importorskip("rerun")
    if not hasattr(rr, "chunk") or not hasattr(rr.chunk, "McapReader"):
        pytest.skip(f"rerun {rr.__version__} has no rerun.chunk.McapReader")
    path = write(tmp_path / "run.mcap")
    reader = rr.chunk.McapReader(path, timeline_type="duration_ns")
    assert reader.info().message_count == 2600
    _check_rerun_boom(reader.stream().to_chunks())
    # The documented Python route to a .rrd file.
    rrd = tmp_path / "run.rrd"
    rr.chunk.McapReader(path, timeline_type="duration_ns").stream().write_rrd(
        rrd, application_id="skidsteer", recording_id="run"
    )
    _check_rerun_boom(rr.chunk.RrdReader(rrd).stream().to_chunks())


def _rerun_cli() -> list[str] | None:
    try:
        import rerun_cli  # noqa: F401
    except ImportError:
        exe = shutil.which("rerun")
        return [exe] if exe else None
    return [sys.executable, "-m", "rerun_cli"]


def test_rerun_cli_converts_recording(tmp_path: Path) -> None:
    rr = pytest.importorskip("rerun")
    cli = _rerun_cli()
    if cli is None:
        pytest.skip("no rerun CLI installed")
    path = write(tmp_path / "run.mcap")
    rrd = tmp_path / "run.rrd"
    # CI=1: the rerun CLI turns its usage analytics off on CI; a test must not phone home.
    env = {**os.environ, "CI": "1"}
    cmd = [*cli, "mcap", "convert", str(path), "--timeline-type", "duration"]
    cmd += ["--application-id", "skidsteer", "-o", str(rrd)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    _check_rerun_boom(rr.chunk.RrdReader(rrd).stream().to_chunks())
    check = subprocess.run(
        [*cli, "mcap", "check", str(path)], env=env, capture_output=True, text=True, timeout=120
    )
    assert check.returncode == 0, check.stderr
    # Table rows: status, id, chunks, topic, issues ("—" when none).
    rows = [line.split() for line in check.stdout.splitlines()]
    status = {r[3]: (r[0], r[4:]) for r in rows if len(r) >= 5 and r[1].isdigit()}
    for topic in ("/boom/state", "/observer/state", "/tf"):
        assert status.get(topic) == ("ok", ["—"]), check.stdout


def test_rerun_cli_checks_multi_chunk_recording(tmp_path: Path) -> None:
    cli = _rerun_cli()
    if cli is None:
        pytest.skip("no rerun CLI installed")
    path = write(tmp_path / "run.mcap", chunk_size=SMALL_CHUNKS)
    env = {**os.environ, "CI": "1"}  # no usage analytics from a test
    check = subprocess.run(
        [*cli, "mcap", "check", str(path)], env=env, capture_output=True, text=True, timeout=120
    )
    assert check.returncode == 0, check.stderr
    rows = [line.split() for line in check.stdout.splitlines()]
    status = {r[3]: (r[0], r[4:]) for r in rows if len(r) >= 5 and r[1].isdigit()}
    for topic in ("/boom/state", "/observer/state", "/tf"):
        assert status.get(topic) == ("ok", ["—"]), check.stdout


def _same(a: Any, b: Any) -> bool:
    return all(np.array_equal(a.boom[k], b.boom[k], equal_nan=True) for k in a.boom) and all(
        np.array_equal(a.observer[k], b.observer[k], equal_nan=True) for k in a.observer
    )


def test_bit_flips_are_refused_or_harmless(tmp_path):
    """A flipped bit anywhere in a recording either leaves what is read identical to the intact
    file (a byte nothing reads, such as padding or the magic's echo) or is refused with a
    ValueError naming the file: never silently different data, never another exception."""
    path = write(tmp_path / "intact.mcap")
    intact = read_recording(path)
    raw = bytearray(path.read_bytes())
    rng = np.random.default_rng(11)
    damaged = tmp_path / "damaged.mcap"
    refused = 0
    for offset in rng.integers(0, len(raw), 150):
        flipped = bytearray(raw)
        flipped[offset] ^= 1 << int(rng.integers(0, 8))
        damaged.write_bytes(bytes(flipped))
        try:
            got = read_recording(damaged)
        except ValueError as exc:
            assert str(damaged) in str(exc)
            refused += 1
            continue
        assert _same(got, intact), f"bit flip at {offset} changed the data silently"
    assert refused > 100  # most bytes are chunk data, which the CRCs guard


def test_a_foreign_schema_on_the_boom_channel_is_refused(tmp_path):
    """Another tool's /boom/state (here a foxglove FrameTransforms) is named, not decoded."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from mcap_protobuf.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as fh, Writer(fh) as writer:
        writer.write_message("/boom/state", FrameTransforms(), log_time=0, publish_time=0)
    with pytest.raises(ValueError, match=r"foreign\.mcap.*/boom/state has schema .*without"):
        read_recording(path)


def test_atomic_target_keeps_the_old_file_on_failure(tmp_path):
    from skidsteer.records.atomic import atomic_target

    target = tmp_path / "table.csv"
    target.write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_target(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert target.read_text() == "old" and sorted(tmp_path.iterdir()) == [target]
    with atomic_target(target) as tmp:
        assert tmp.suffix == ".csv"  # writers that pick the format by the suffix still can
        tmp.write_text("new")
    assert target.read_text() == "new" and sorted(tmp_path.iterdir()) == [target]


def test_sigterm_ends_a_run_like_ctrl_c(tmp_path: Path) -> None:
    """SIGTERM once the run has started (its first progress figure on stderr): exit 143, one
    last line, no traceback, no recording and no partial file."""
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "skidsteer.cli", "run", "lower-fast"]
        + ["--set", "simulation.timestep_s=2e-5", "--out", str(tmp_path / "x.mcap")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    seen = b""
    deadline = time.monotonic() + 300
    while b"%" not in seen and time.monotonic() < deadline:
        chunk = os.read(proc.stderr.fileno(), 64)
        if not chunk:
            break
        seen += chunk
    assert b"%" in seen, seen
    proc.send_signal(signal.SIGTERM)
    _, err_rest = proc.communicate(timeout=120)
    err = (seen + err_rest).decode()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "skidsteer: terminated"
    assert list(tmp_path.iterdir()) == []
