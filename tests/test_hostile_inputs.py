"""Hostile input, fuzzed: every argument vector ends in exit 0 or in exit 2 with one line on
stderr; a damaged recording is refused in one line or gives exactly the intact file's output;
a full disk or a file system out of inodes costs nothing that was already on it.

The fuzz tests draw the same cases on every run (``derandomize``), and print how many they
tried (``pytest -s``).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from skidsteer import cli
from skidsteer.records.recording import read_recording

CLI_EXAMPLES = 150
RECORDING_EXAMPLES = 150
# No shrinking: each example runs CLI commands (about a second), and shrinking a failure
# through them took over 15 minutes; the failing example is reported as drawn.
FUZZ = settings(
    max_examples=CLI_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    phases=(Phase.explicit, Phase.generate),
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

TINY_TOML = (
    'name = "tiny"\nduration_s = 0.3\nstart_fraction = 0.95\n'
    "joystick = [[0.0, 0.0], [0.05, -1.0]]\n"
)


@contextlib.contextmanager
def _inside(directory: Path) -> Iterator[Path]:
    old = Path.cwd()
    os.chdir(directory)
    try:
        yield directory
    finally:
        os.chdir(old)


def _call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[Any, str, str]:
    """``cli.main(argv)`` in this process: (exit code or "reached", stdout, stderr)."""
    capsys.readouterr()
    try:
        code: Any = cli.main(argv)
    except SystemExit as exc:  # --help and friends
        code = exc.code
    except _ReachedError:
        code = "reached"
    out, err = capsys.readouterr()
    return code, out, err


def _assert_one_line_error(err: str, argv: list[str]) -> str:
    lines = err.splitlines()
    assert "Traceback" not in err, (argv, err)
    assert len(lines) == 1 and lines[0].startswith("skidsteer: error: "), (argv, err)
    return lines[0]


def _leftovers(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if ".partial" in p.name or p.name.endswith(".probe")]


# -- a recording, written once --------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_recording(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """A 0.3 s lowering (three quadrant switches, 60 kB), with its data-section CRC stamped
    into DataEnd as mcap's writer does with ``enable_data_crcs``: the recording as written
    leaves the metadata record unguarded (see test_a_flip_in_the_metadata_is_refused)."""
    d = tmp_path_factory.mktemp("tiny")
    (d / "tiny.toml").write_text(TINY_TOML)
    with _inside(d):
        assert cli.main(["run", "tiny.toml", "--out", "rec.mcap"]) == 0
    return _with_data_crc((d / "rec.mcap").read_bytes())


def _with_data_crc(raw: bytes) -> bytes:
    summary_start = struct.unpack_from("<Q", raw, len(raw) - 28)[0]  # footer's first field
    data_end = summary_start - 13
    assert raw[data_end] == 0x0F
    crc = zlib.crc32(raw[:data_end])
    return raw[: data_end + 9] + struct.pack("<I", crc) + raw[data_end + 13 :]


def _foreign_files(intact: bytes, d: Path) -> dict[str, bytes]:
    """Recordings of another tool, and ours with another tool's channel added."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from mcap_protobuf.writer import Writer as ProtobufWriter

    files: dict[str, bytes] = {}
    for name, topic in (("foreign_boom", "/boom/state"), ("no_boom", "/camera/tf")):
        path = d / f"{name}.mcap"
        with open(path, "wb") as fh, ProtobufWriter(fh) as writer:
            writer.write_message(topic, FrameTransforms(), log_time=0, publish_time=0)
        files[name] = path.read_bytes()

    path = d / "ours.mcap"
    path.write_bytes(intact)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        messages = [(c.id, m) for _, c, m in reader.iter_messages(log_time_order=False)]
        metadata = list(reader.iter_metadata())
        attachments = list(reader.iter_attachments())
    out = d / "extra_channel.mcap"
    with open(out, "wb") as fh:
        w = Writer(fh)
        w.start()
        sids = {
            s.id: w.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()
        }
        cids = {
            c.id: w.register_channel(c.topic, c.message_encoding, sids[c.schema_id], c.metadata)
            for c in summary.channels.values()
        }
        foreign = w.register_channel(
            "/camera/info", "json", w.register_schema("camera.Info", "jsonschema", b"{}")
        )
        w.add_message(foreign, log_time=0, data=b'{"fps": 30}', publish_time=0)
        for cid, m in messages:
            w.add_message(cids[cid], m.log_time, m.data, m.publish_time, m.sequence)
        for record in metadata:
            w.add_metadata(record.name, record.metadata)
        for a in attachments:
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        w.finish()
    files["extra_channel"] = out.read_bytes()
    files["empty"] = b""
    files["png"] = b"\x89PNG\r\n\x1a\n" + bytes(200)
    files["magic_only"] = b"\x89MCAP0\r\n" * 2
    return files


COMMANDS = {
    "score": ["score", "rec.mcap"],
    "export": ["export", "rec.mcap", "--out", "out/x"],
    "plot": ["plot", "rec.mcap", "--out", "out/p.png"],
}


def _outputs(
    directory: Path, capsys: pytest.CaptureFixture[str]
) -> dict[str, tuple[Any, str, str, dict[str, bytes]]]:
    """Each command on ``directory/rec.mcap``: code, stdout, stderr, the files in out/."""
    results = {}
    with _inside(directory):
        for name, argv in COMMANDS.items():
            out_dir = directory / "out"
            shutil.rmtree(out_dir, ignore_errors=True)
            out_dir.mkdir()
            code, out, err = _call(argv, capsys)
            files = {p.name: p.read_bytes() for p in sorted(out_dir.iterdir())}
            results[name] = (code, out, err, files)
    return results


def _outside_chunks(raw: bytes) -> list[int]:
    """Offsets of the bytes no chunk CRC guards (header, metadata, attachment, indexes,
    summary, footer): a tenth of the file, where a flip is most likely to pass unseen."""
    offsets, pos = list(range(8)), 8
    while pos + 9 <= len(raw):
        opcode, length = struct.unpack_from("<BQ", raw, pos)
        end = min(pos + 9 + length, len(raw))
        offsets += range(pos, pos + 9) if opcode == 0x06 else range(pos, end)
        pos = end
    return offsets + list(range(pos, len(raw)))


_damage = st.one_of(
    st.tuples(
        st.just("flip outside chunks"),
        st.lists(
            st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 7)), min_size=1, max_size=2
        ),
    ),
    st.tuples(
        st.just("flip"),
        st.lists(
            st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 7)), min_size=1, max_size=3
        ),
    ),
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("append"), st.binary(min_size=1, max_size=64)),
    st.tuples(
        st.just("overwrite"),
        st.tuples(st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=16)),
    ),
    st.tuples(
        st.just("foreign"),
        st.sampled_from(["foreign_boom", "no_boom", "extra_channel", "empty", "png", "magic_only"]),
    ),
)


def _damaged(intact: bytes, damage: tuple[str, Any], foreign: dict[str, bytes]) -> bytes:
    kind, how = damage
    raw = bytearray(intact)
    if kind == "flip":
        for where, bit in how:
            raw[int(where * len(raw))] ^= 1 << bit
    elif kind == "flip outside chunks":
        outside = _outside_chunks(intact)
        for where, bit in how:
            raw[outside[int(where * len(outside))]] ^= 1 << bit
    elif kind == "truncate":
        del raw[int(how * len(raw)) :]
    elif kind == "append":
        raw += how
    elif kind == "overwrite":
        at = int(how[0] * len(raw))
        raw[at : at + len(how[1])] = how[1]
    else:
        return foreign[how]
    return bytes(raw)


def test_damaged_recordings_are_refused_in_one_line_or_read_as_intact(
    tiny_recording: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Bit flips, truncations, garbage appended or written over, other tools' files: `score`,
    `export` and `plot` either exit 0 with stdout and files identical to the intact file's, or
    exit 2 with one line naming the file, nothing in the output directory."""
    ref_dir = tmp_path / "ref"
    ref_dir.mkdir()
    (ref_dir / "rec.mcap").write_bytes(tiny_recording)
    reference = _outputs(ref_dir, capsys)
    assert all(r[0] == 0 for r in reference.values()), reference
    assert reference["export"][3] and reference["plot"][3]
    foreign = _foreign_files(tiny_recording, tmp_path)
    tally = {"identical": 0, "refused": 0}

    @settings(FUZZ, max_examples=RECORDING_EXAMPLES)
    @given(damage=_damage)
    def check(damage: tuple[str, Any]) -> None:
        raw = _damaged(tiny_recording, damage, foreign)
        with tempfile.TemporaryDirectory(dir=tmp_path) as d:
            (Path(d) / "rec.mcap").write_bytes(raw)
            for name, (code, out, err, files) in _outputs(Path(d), capsys).items():
                if code == 0:
                    assert (out, files) == reference[name][1::2], (name, damage)
                    tally["identical"] += 1
                    continue
                assert code == 2, (name, damage, code, err)
                assert "rec.mcap" in _assert_one_line_error(err, [name, repr(damage)])
                assert files == {}, (name, damage, files)
                tally["refused"] += 1
            assert not _leftovers(Path(d))

    check()
    print(f"\ndamaged recordings: {RECORDING_EXAMPLES} cases x 3 commands, {tally}")
    assert sum(tally.values()) == 3 * RECORDING_EXAMPLES
    assert tally["refused"] > tally["identical"]  # most bytes are guarded by a CRC


def test_a_flip_in_the_metadata_is_refused(
    tiny_recording: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The writer stores the data section's CRC, which guards the metadata record: a flipped
    digit of the payload there is refused, not plotted under a wrong title."""
    summary_start = struct.unpack_from("<Q", tiny_recording, len(tiny_recording) - 28)[0]
    assert struct.unpack_from("<I", tiny_recording, summary_start - 4)[0] != 0
    raw = bytearray(tiny_recording)
    at = raw.index(b'"payload_kg": 0.0') + len('"payload_kg": ')
    raw[at] ^= 0x04  # 0 -> 4
    (tmp_path / "rec.mcap").write_bytes(bytes(raw))
    with _inside(tmp_path):
        code, _, err = _call(["plot", "rec.mcap", "--out", "p.png"], capsys)
    assert code == 2, "a damaged metadata record was plotted"
    assert "data section fails its CRC" in err
    with pytest.raises(ValueError, match="data section fails its CRC"):
        read_recording(tmp_path / "rec.mcap")


def test_data_section_crc_guards_the_metadata(
    tiny_recording: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Where the file has a data-section CRC, the same flip is refused."""
    raw = bytearray(tiny_recording)
    at = raw.index(b'"payload_kg": 0.0') + len('"payload_kg": ')
    raw[at] ^= 0x04
    (tmp_path / "rec.mcap").write_bytes(bytes(raw))
    with _inside(tmp_path):
        code, _, err = _call(["plot", "rec.mcap", "--out", "p.png"], capsys)
    assert code == 2
    assert "data section fails its CRC" in _assert_one_line_error(err, ["plot"])
    assert not (tmp_path / "p.png").exists()


# -- the argument vectors ---------------------------------------------------------------------
class _ReachedError(Exception):
    """Raised in place of the long work (simulating, sweeping, analysing, viewing): the
    arguments were accepted."""


def _reached(*args: Any, **kwargs: Any) -> Any:
    raise _ReachedError


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _param_names() -> list[str]:
    from skidsteer.run.params import RunParams

    return [r.name for r in RunParams().rows()]


_garbage = st.text(
    st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00/"), max_size=12
)
_numbers = st.sampled_from(
    "0 -0 1 -1 0.5 8 9 100 101 300 840 841 1680 1681 1e309 -1e309 nan inf -inf 1e-9 1e-6 "
    "0x10 1_000 1e400 4300 99999999999999999999 0:840:120 840:0:1 0:840:0 0:840:1e-9 "
    "0:1e9:1 1,2 , :: 6,8 0,-1 ".split(" ")
    + [" 5 ", "1\n", "a\nb", "\t", "\u2028", "é", "--", "-", "--json"]
)
_paths = st.sampled_from(
    [
        "rec.mcap",
        "bad.mcap",
        "missing.mcap",
        "adir",
        "adir.png",
        "adir.mcap",
        "adir.rrd",
        "afile/x.mcap",
        "afile/x.png",
        "nodir/x.mcap",
        "/sys/x.mcap",
        "/sys/x.png",
        "/nonexistent/x.rrd",
        "x.png",
        "x.mcap",
        "x.rrd",
        "x.txt",
        "x",
        "",
        ".",
        "..",
        "s.toml",
        "bad.toml",
        "traverse.toml",
        "missing.toml",
    ]
)
_sets = st.builds(
    "{}={}".format,
    st.sampled_from(_param_names() + ["scenario.ramp_s", "hydraulics.nope", "", " "]),
    st.one_of(_numbers, _garbage),
)


# Values an option takes, so that many vectors pass the checks and reach the work.
_GOOD = {
    "payload_kg": ["0", "300", "840", "0,300", "0:840:420"],
    "points": ["9", "50"],
    "seed": ["0", "7"],
    "out": ["x.mcap", "x.png", "x", "adir/x.mcap", "adir/x"],
    "set": ["hydraulics.pump.tau_s=0.03", "simulation.timestep_s=1e-3", "scenario.ramp_s=0.2"],
    "plant_set": ["hydraulics.bulk_modulus_pa=1.2e9"],
    "phi_rad": ["0.1", "0.24"],
    "hysteresis_bar": ["2", "0"],
    "sensors": ["ideal", "realistic", "ideal,realistic"],
    "seeds": ["1", "1,2"],
    "speed": ["0.5", "0.2:1:0.4"],
    "vary": ["hydraulics.friction.coulomb_n=500,1500"],
    "save": ["x.rrd"],
    "plot": ["x.png"],
    "scenario": ["hold", "lower-fast", "s.toml"],
    "path": ["rec.mcap"],
}


def _value(action: argparse.Action) -> st.SearchStrategy[str]:
    good = list(action.choices or []) + _GOOD.get(action.dest, [])
    hostile = st.one_of(_garbage, _numbers, _paths, _sets)
    if not good:
        return hostile
    return st.integers(0, 2).flatmap(lambda k: hostile if k == 0 else st.sampled_from(good))


@st.composite
def _argv(draw: st.DrawFn) -> list[str]:
    commands = _commands()
    name = draw(st.sampled_from(sorted(commands)))
    actions = [a for a in commands[name]._actions if a.option_strings != ["-h", "--help"]]
    argv = [name]
    for a in actions:
        if not a.option_strings:  # a positional: usually given
            if draw(st.integers(0, 9)):
                argv.append(draw(_value(a)))
            continue
        for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2]))):
            argv.append(draw(st.sampled_from(a.option_strings)))
            if a.nargs != 0:
                argv.append(draw(_value(a)))
    if draw(st.integers(0, 5)) == 0:  # something no command takes
        argv.insert(draw(st.integers(1, len(argv))), draw(st.one_of(_garbage, st.just("--nope"))))
    return argv


def _fixture_dir(d: Path, recording: bytes) -> None:
    (d / "rec.mcap").write_bytes(recording)
    (d / "bad.mcap").write_bytes(recording[:5000])
    for name in ("adir", "adir.png", "adir.mcap", "adir.rrd"):
        (d / name).mkdir()
    (d / "afile").write_text("a file, not a directory")
    (d / "s.toml").write_text(TINY_TOML)
    (d / "bad.toml").write_text("duration_s = [unclosed\n")
    (d / "traverse.toml").write_text(TINY_TOML.replace('"tiny"', '"../../evil"'))


@pytest.mark.parametrize("seed_note", ["per-command options", "any token anywhere"])
def test_every_argument_vector_ends_in_exit_0_or_one_line_exit_2(
    seed_note: str,
    tiny_recording: bytes,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Random values for every option of every command (numbers out of range, non-finite,
    garbage text, NAME=VALUE pairs, paths that are directories, files or missing), and random
    tokens: exit 0, or exit 2 with one line and no traceback, and no .partial or probe file
    left. The long work is replaced by a stop (_ReachedError) that counts as accepted."""
    import observer.analysis
    import skidsteer.run.batch
    import skidsteer.run.simulation
    import skidsteer.studies.design_map
    import skidsteer.studies.roc
    import skidsteer.views.viewer

    for module, name in [
        (skidsteer.run.simulation, "simulate"),
        (skidsteer.run.batch, "sweep"),
        (skidsteer.studies.roc, "roc_table"),
        (skidsteer.studies.design_map, "run_map"),
        (observer.analysis, "analysis_report"),
        (skidsteer.views.viewer, "recording_to_rerun"),
        (skidsteer.views.viewer, "view_recording"),
    ]:
        monkeypatch.setattr(module, name, _reached)
    names = sorted(_commands())
    tokens = st.one_of(
        _garbage,
        _numbers,
        _paths,
        _sets,
        st.sampled_from(names),
        st.sampled_from(
            sorted({o for p in _commands().values() for o in p._option_string_actions})
        ),
    )
    strategy = _argv() if seed_note == "per-command options" else st.lists(tokens, max_size=6)
    tally: dict[Any, int] = {}

    @FUZZ
    @given(argv=strategy)
    def check(argv: list[str]) -> None:
        with tempfile.TemporaryDirectory(dir=tmp_path) as d, _inside(Path(d)):
            _fixture_dir(Path(d), tiny_recording)
            code, _, err = _call(argv, capsys)
            if code == 2:
                _assert_one_line_error(err, argv)
            else:
                assert code in (0, "reached"), (argv, code, err)
                assert "Traceback" not in err, (argv, err)
            assert not _leftovers(Path(d)), argv
            assert not list(Path(d).parent.parent.rglob("*evil*")), argv
        tally[code] = tally.get(code, 0) + 1

    check()
    print(f"\nargument vectors ({seed_note}): {CLI_EXAMPLES} cases, by outcome {tally}")
    assert sum(tally.values()) == CLI_EXAMPLES
    assert tally.get(2, 0) and (tally.get(0, 0) + tally.get("reached", 0))  # both outcomes seen


# -- full disk, no inodes ---------------------------------------------------------------------
@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Any]:
    """A factory of tiny tmpfs mounts (root only), each unmounted afterwards."""
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root")
    mounted: list[Path] = []

    def mount(name: str, options: str) -> Path:
        d = tmp_path / name
        d.mkdir()
        res = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)], capture_output=True
        )
        if res.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
        mounted.append(d)
        return d

    yield mount
    for d in mounted:
        subprocess.run(["umount", str(d)], check=False)


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "skidsteer.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_a_full_disk_leaves_the_old_files_and_no_partial(
    small_fs: Any, tiny_recording: bytes, tmp_path: Path
) -> None:
    """A 64 kB file system, nearly full: the run (340 kB), the export, the plot and the Rerun
    file each fail with exit 2 and one line saying there is no space, and where; the older
    files at their targets are intact, and no .partial is left (Rerun's own file sink blocked
    for good here)."""
    full = small_fs("full", "size=64k")
    names = ("x.mcap", "x.boom.csv", "x.observer.csv", "p.png", "v.rrd")
    old = {n: f"old {n}".encode() for n in names}
    for n, data in old.items():
        (full / n).write_bytes(data)
    (full / "filler").write_bytes(bytes(40 * 1024))
    rec = tmp_path / "rec.mcap"
    rec.write_bytes(tiny_recording)
    for args in (
        ["run", "hold", "--out", str(full / "x.mcap")],
        ["export", str(rec), "--out", str(full / "x")],
        ["plot", str(rec), "--out", str(full / "p.png")],
        ["view", str(rec), "--save", str(full / "v.rrd")],
    ):
        res = _cli(*args)
        assert res.returncode == 2, (args, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
        assert "No space left on device" in lines[0] and str(full / "") in lines[0], lines
        assert {p.name: p.read_bytes() for p in full.iterdir() if p.name != "filler"} == old


def test_a_directory_out_of_inodes_is_refused_before_the_run(small_fs: Any) -> None:
    """os.access says yes (root, permissions fine), yet no file can be made: the probe in the
    output check refuses before the simulation starts; the older file survives."""
    full = small_fs("inodes", "size=1m,nr_inodes=2")  # the root directory and one file
    (full / "x.mcap").write_bytes(b"old")
    res = _cli("run", "lower-fast", "--out", str(full / "x.mcap"))
    assert res.returncode == 2
    line = res.stderr.strip()
    assert "cannot create a file in" in line and "No space left on device" in line, line
    assert "\n" not in line
    assert [p.name for p in full.iterdir()] == ["x.mcap"] and (
        full / "x.mcap"
    ).read_bytes() == b"old"


# -- smaller cases ----------------------------------------------------------------------------
def test_a_payload_range_of_a_million_payloads_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A step typed too small would build a list of 8e11 payloads (memory, then hours)."""
    code, _, err = _call(["sweep", "hold", "--payload-kg", "0:840:1e-9"], capsys)
    assert code == 2
    assert "payloads" in _assert_one_line_error(err, ["sweep"]) and "at most" in err


def test_analyze_states_its_default_design_point() -> None:
    """`analyze` defaults to the nominal design point, `info` to the empty bucket: each help
    says so, and analyze's help names the point the model actually uses."""
    from observer.linear_model import NOMINAL_PAYLOAD_KG, NOMINAL_PHI_RAD

    assert (cli.machine.ANALYZE_PAYLOAD_KG, cli.machine.ANALYZE_PHI_RAD) == (
        NOMINAL_PAYLOAD_KG,
        NOMINAL_PHI_RAD,
    )
    commands = _commands()
    helps = {
        (name, a.dest): a.help
        for name in ("analyze", "info")
        for a in commands[name]._actions
        if a.dest in ("payload_kg", "phi_rad")
    }
    assert (
        f"default: {NOMINAL_PAYLOAD_KG:g}, the nominal design point"
        in helps["analyze", "payload_kg"]
    )
    assert f"default: {NOMINAL_PHI_RAD:g}" in helps["analyze", "phi_rad"]
    assert "default: 0, the empty bucket" in helps["info", "payload_kg"]


def test_line_breaks_in_an_argument_stay_on_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _call(["info", "--nope", "a\nb\u2028c"], capsys)
    assert code == 2
    assert "a\\nb\\u2028c" in _assert_one_line_error(err, ["info"])


# -- measured logs: import, identify, observe -------------------------------------------------
LOG_EXAMPLES = 80


@pytest.fixture(scope="module")
def measured_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """A machine's CSV log (psi, mm, percent, ms; 3 s of lifting and lowering 400 kg), its
    map, the recording it imports to (its data-section CRC stamped, as the tiny recording's),
    the model identified from it, and the recording as a foreign MCAP log with its map."""
    import dataclasses as dc

    from skidsteer.records.run_file import save_run
    from skidsteer.run.scenarios import resolve
    from skidsteer.studies import id_validation as iv

    d = tmp_path_factory.mktemp("measured")
    run = iv.simulate_plant(
        iv.PLANTS[2], dc.replace(resolve("lift-lower"), duration_s=3.0), 400.0, 1
    )
    iv.write_machine_csv(run, d / "log.csv")
    (d / "map.toml").write_text(iv.MAP_TOML)
    with _inside(d):
        assert cli.main(["import", "log.csv", "--map", "map.toml", "--out", "imp.mcap"]) == 0
        imported = _with_data_crc((d / "imp.mcap").read_bytes())
        (d / "imp.mcap").write_bytes(imported)
        assert cli.main(["identify", "imp.mcap", "--out", "model.toml"]) == 0
    save_run(run, d / "sim.mcap")
    mcap_map = '[log]\ntopic = "/observer/state"\n' + "".join(
        f'[signals.{s}]\ncolumn = "{c}"\n'
        for s, c in (
            ("p_a_pa", "p_a_meas_pa"),
            ("p_b_pa", "p_b_meas_pa"),
            ("disp_m3", "disp_meas_m3"),
            ("disp_cmd_m3", "disp_applied_m3"),
            ("x_m", "x_meas_m"),
        )
    )
    return {
        "log.csv": (d / "log.csv").read_bytes(),
        "map.toml": iv.MAP_TOML.encode(),
        "imp.mcap": imported,
        "model.toml": (d / "model.toml").read_bytes(),
        "log.mcap": _with_data_crc((d / "sim.mcap").read_bytes()),
        "mcap_map.toml": mcap_map.encode(),
    }


LOG_COMMANDS = {
    "import": ["import", "log.csv", "--map", "map.toml", "--out", "out/r.mcap"],
    "import_mcap": ["import", "log.mcap", "--map", "mcap_map.toml", "--out", "out/r.mcap"],
    "identify": ["identify", "imp.mcap", "--out", "out/m.toml"],
    "observe": ["observe", "imp.mcap", "--model", "model.toml", "--out", "out/o.mcap"],
}


def _digests(files: dict[str, bytes]) -> dict[str, str]:
    return {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}


def _run_in(d: Path, argv: list[str], capsys: pytest.CaptureFixture[str]):
    """``argv`` in ``d`` with an empty out/: (code, stdout, stderr, {name: bytes} in out/)."""
    out_dir = d / "out"
    shutil.rmtree(out_dir, ignore_errors=True)
    out_dir.mkdir()
    with _inside(d):
        code, out, err = _call(argv, capsys)
    return code, out, err, {p.name: p.read_bytes() for p in sorted(out_dir.iterdir())}


def _assert_refused(code: Any, err: str, files: dict[str, bytes], d: Path, why: Any) -> str:
    assert code == 2, (why, code, err)
    line = _assert_one_line_error(err, [repr(why)])
    assert files == {}, (why, sorted(files))
    assert not _leftovers(d), why
    return line


def _csv_rows(raw: bytes) -> list[list[str]]:
    return [r.split(",") for r in raw.decode().splitlines()]


def _csv_bytes(rows: list[list[str]]) -> bytes:
    return ("\n".join(",".join(r) for r in rows) + "\n").encode()


_cell = st.tuples(st.floats(0, 1, exclude_max=True), st.floats(0, 1, exclude_max=True))
_csv_damage = st.one_of(
    st.tuples(st.just("drop column"), st.integers(0, 6)),
    st.tuples(st.just("rename column"), st.integers(0, 6), _garbage),
    st.tuples(
        st.just("bad value"),
        _cell,
        st.sampled_from(["nan", "NaN", "inf", "-inf", "1e400", "", " ", "x", "1,5", "0x10", "--"]),
    ),
    st.tuples(st.just("time backwards"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("time repeated"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("short row"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("long row"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(
        st.just("bytes"), st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=8)
    ),
    st.tuples(st.just("header only"), st.just(None)),
    st.tuples(st.just("time huge"), st.sampled_from(["1e12", "1e300", "9e15"])),
)


def _damaged_csv(raw: bytes, damage: tuple[Any, ...]) -> bytes:
    kind = damage[0]
    rows = _csv_rows(raw)
    body = len(rows) - 1
    if kind == "drop column":
        return _csv_bytes([r[: damage[1]] + r[damage[1] + 1 :] for r in rows])
    if kind == "rename column":
        rows[0][damage[1]] = damage[2].replace(",", "").replace("\n", "") or "?"
        return _csv_bytes(rows)
    if kind == "bad value":
        (row, col), value = damage[1], damage[2]
        rows[1 + int(row * body)][int(col * len(rows[0]))] = value
        return _csv_bytes(rows)
    at = 1 + int(damage[1] * (body - 1)) if isinstance(damage[1], float) else 1
    if kind == "time backwards":
        rows[at], rows[at + 1] = rows[at + 1], rows[at]
    elif kind == "time repeated":
        rows[at + 1][0] = rows[at][0]
    elif kind == "short row":
        rows[at] = rows[at][:-1]
    elif kind == "long row":
        rows[at] = rows[at] + ["1"]
    elif kind == "truncate":
        return raw[: int(damage[1] * len(raw))]
    elif kind == "bytes":
        pos = int(damage[1] * len(raw))
        return raw[:pos] + damage[2] + raw[pos + len(damage[2]) :]
    elif kind == "header only":
        return _csv_bytes(rows[:1])
    elif kind == "time huge":  # a logger's clock jump: the last sample far in the future
        rows[-1][0] = damage[1]
    return _csv_bytes(rows)


_map_damage = st.one_of(
    st.tuples(
        st.just("unit"),
        st.sampled_from(["PA_psi", "PB_psi", "swash_pct", "stroke_mm", "joystick_pct"]),
        st.sampled_from(["PSI", "Psi", "ps", "psi ", "bar.", "mm2", "%", "pct", "", "1", "m/s"]),
    ),
    st.tuples(st.just("time unit"), st.sampled_from(["sec", "MS", "msec", "", "h", "ns"])),
    st.tuples(st.just("signal"), st.sampled_from(["p_a", "pa_pa", "x", "disp", "phi"])),
    st.tuples(st.just("column"), st.sampled_from(["PA_PSI", "PA psi", "", "pa_psi"])),
    st.tuples(st.just("scale"), st.sampled_from(['"2"', "nan", "inf", "true", "[1]", "0", "-0.0"])),
    st.tuples(st.just("drop"), st.sampled_from(["p_a_pa", "p_b_pa", "x_m", "[log]"])),
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(
        st.just("kinematics"),
        st.sampled_from(
            [
                "phi = [0.0, 1.0]\nx = [0.0]",
                "phi = [1.0, 0.0]\nx = [0.0, 0.5]",
                "phi = [0.0, 1.0]\nx = [0.2, 0.2]",
                'phi = "0, 1"\nx = [0.0, 0.5]',
                "phi = [0.0, nan]\nx = [0.0, 0.5]",
                'phi = [0.0, 1.0]\nx = [0.0, 0.5]\nphi_unit = "grad"',
                "phi = [0.0, 1.0]\nx = [0.0, 0.5]\nx_mm = 1",
            ]
        ),
    ),
)


def _damaged_map(text: str, damage: tuple[Any, ...]) -> str:
    kind = damage[0]
    if kind == "unit":
        head, tail = text.split(f'column = "{damage[1]}"\n', 1)
        unit_line, rest = tail.split("\n", 1)
        return f'{head}column = "{damage[1]}"\nunit = "{damage[2]}"\n{rest}'
    if kind == "time unit":
        return text.replace('time_unit = "ms"', f'time_unit = "{damage[1]}"')
    if kind == "signal":
        return text.replace("[signals.p_a_pa]", f"[signals.{damage[1]}]")
    if kind == "column":
        return text.replace('"PA_psi"', f'"{damage[1]}"')
    if kind == "scale":
        return text.replace('unit = "psi"\n', f'unit = "psi"\nscale = {damage[1]}\n', 1)
    if kind == "drop":
        name = damage[1]
        if name == "[log]":
            return text.replace("[log]\n", "")
        head, tail = text.split(f"[signals.{name}]\n", 1)
        return head + tail.split("\n", 2)[2]
    if kind == "truncate":
        return text[: int(damage[1] * len(text))]
    # A boom-angle log: the position column mapped as an angle, with a damaged table.
    return (
        text.replace("[signals.x_m]", "[signals.phi_rad]").replace('unit = "mm"', 'unit = "deg"')
        + f"[kinematics]\n{damage[1]}\n"
    )


def _log_dir(d: Path, files: dict[str, bytes]) -> None:
    for name, raw in files.items():
        (d / name).write_bytes(raw)


def test_damaged_logs_and_maps_are_refused_in_one_line(
    measured_files: dict[str, bytes], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A machine's CSV with a column missing or renamed, NaN, infinity or text in a cell,
    time that runs backwards or repeats, rows short or long, truncated, bytes written over;
    a map with unit typos, unknown signals or columns, bad scales, a signal left out,
    truncated, a damaged kinematics table: `import` exits 0 with the intact file's signals or
    2 with one line that names the value and what is allowed, and leaves out/ empty."""
    from skidsteer.records.recording import read_recording

    ref = tmp_path / "ref"
    ref.mkdir()
    _log_dir(ref, measured_files)
    code, _, err, files = _run_in(ref, LOG_COMMANDS["import"], capsys)
    assert code == 0 and list(files) == ["r.mcap"], err
    intact = read_recording(ref / "out" / "r.mcap").boom
    tally = {"same": 0, "refused": 0}
    lines = []

    @settings(FUZZ, max_examples=LOG_EXAMPLES)
    @given(
        damage=st.one_of(
            _csv_damage.map(lambda d: ("csv", d)), _map_damage.map(lambda d: ("map", d))
        )
    )
    def check(damage: tuple[str, Any]) -> None:
        which, how = damage
        with tempfile.TemporaryDirectory(dir=tmp_path) as d:
            _log_dir(Path(d), measured_files)
            if which == "csv":
                (Path(d) / "log.csv").write_bytes(_damaged_csv(measured_files["log.csv"], how))
            else:
                text = _damaged_map(measured_files["map.toml"].decode(), how)
                (Path(d) / "map.toml").write_text(text)
            code, _, err, files = _run_in(Path(d), LOG_COMMANDS["import"], capsys)
            if code == 0:
                # accepted: the intact log's signals (a truncated log: a prefix of them)
                boom = read_recording(Path(d) / "out" / "r.mcap").boom
                n = len(boom["t_s"]) - 2
                assert n > 0 and (how[0] == "truncate" or n >= len(intact["t_s"]) - 3), damage
                for k in ("p_a_pa", "p_b_pa", "x_m", "disp_m3", "disp_cmd_m3"):
                    np.testing.assert_array_equal(boom[k][:n], intact[k][:n], err_msg=str(damage))
                tally["same"] += 1
                return
            line = _assert_refused(code, err, files, Path(d), damage)
            kind = how[0]
            if kind in ("bad value", "short row", "long row"):
                assert " line " in line, (damage, line)
            if kind in ("time backwards", "time repeated"):
                assert "strictly increasing" in line, (damage, line)
            if kind == "unit":
                assert repr(how[2]) in line and "allowed" in line, (damage, line)
            if kind == "time huge":
                assert "time_unit" in line, (damage, line)
            lines.append(line)
            tally["refused"] += 1

    check()
    print(f"\ndamaged logs and maps: {LOG_EXAMPLES} cases, {tally}")
    for line in lines[:40]:
        print("  ", line[:200])
    assert tally["refused"] > 0


_model_damage = st.one_of(
    st.tuples(
        st.just("value"),
        st.sampled_from(
            ["bulk_modulus_pa", "m_eq_kg", "c_v_n_s_m", "tau_p_s", "k_li_m3_s_pa", "sample_time_s"]
        ),
        st.sampled_from(["nan", "inf", "-1.0", "0", '"1e9"', "true", "[1.0]", "1e400", "0.5"]),
    ),
    st.tuples(st.just("format"), st.sampled_from(['"skidsteer-linear-model/2"', '""', "1"])),
    st.tuples(st.just("drop"), st.sampled_from(["[model]", "tau_p_s", "format"])),
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(
        st.just("bytes"), st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=4)
    ),
)


def _damaged_model(raw: bytes, damage: tuple[Any, ...]) -> bytes:
    import re

    kind = damage[0]
    text = raw.decode()
    if kind == "value":
        # the key's first line (in [model], or the top-level sample time)
        return re.sub(
            rf"(?m)^{damage[1]} = [^ \n]*", f"{damage[1]} = {damage[2]}", text, count=1
        ).encode()
    if kind == "format":
        return re.sub(r"(?m)^format = .*$", f"format = {damage[1]}", text).encode()
    if kind == "drop":
        key = damage[1]
        if key == "[model]":
            return text.replace("[model]\n", "").encode()
        return re.sub(rf"(?m)^{key} = .*\n", "", text, count=1).encode()
    if kind == "truncate":
        return raw[: int(damage[1] * len(raw))]
    pos = int(damage[1] * len(raw))
    return raw[:pos] + damage[2] + raw[pos + len(damage[2]) :]


def test_damaged_recordings_models_and_mcap_logs_are_refused_in_one_line(
    measured_files: dict[str, bytes],
    tiny_recording: bytes,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """An imported recording damaged (flips, truncations, garbage, other tools' files) for
    `identify` and `observe`, a foreign MCAP log damaged for `import`, a MODEL.toml with bad
    values, another format, a key left out, truncated or written over for `observe`: exit 0
    with the intact input's outputs (a model that still reads: any valid run), or exit 2 with
    one line and out/ empty."""
    from skidsteer.records.recording import read_recording

    ref = tmp_path / "ref"
    ref.mkdir()
    _log_dir(ref, measured_files)
    reference = {}
    for name, argv in LOG_COMMANDS.items():
        reference[name] = _run_in(ref, argv, capsys)
        assert reference[name][0] == 0, reference[name]
        if name == "import_mcap":
            intact_import = read_recording(ref / "out" / "r.mcap").boom
    foreign = _foreign_files(tiny_recording, tmp_path)
    targets = {"imp.mcap": ("identify", "observe"), "log.mcap": ("import_mcap",)}
    tally = {"same": 0, "refused": 0, "model read": 0, "foreign read": 0}

    @settings(FUZZ, max_examples=LOG_EXAMPLES)
    @given(
        target=st.sampled_from(["imp.mcap", "log.mcap", "model.toml"]),
        damage=_damage,
        model_damage=_model_damage,
    )
    def check(target: str, damage: tuple[str, Any], model_damage: tuple[Any, ...]) -> None:
        with tempfile.TemporaryDirectory(dir=tmp_path) as d:
            _log_dir(Path(d), measured_files)
            if target == "model.toml":
                raw = _damaged_model(measured_files[target], model_damage)
                (Path(d) / target).write_bytes(raw)
                code, _, err, files = _run_in(Path(d), LOG_COMMANDS["observe"], capsys)
                if code == 0:
                    assert list(files) == ["o.mcap"] and not _leftovers(Path(d)), model_damage
                    tally["model read"] += 1
                else:
                    line = _assert_refused(code, err, files, Path(d), model_damage)
                    assert "model.toml" in line, line
                    tally["refused"] += 1
                return
            (Path(d) / target).write_bytes(_damaged(measured_files[target], damage, foreign))
            for name in targets[target]:
                code, out, err, files = _run_in(Path(d), LOG_COMMANDS[name], capsys)
                if code != 0:
                    line = _assert_refused(code, err, files, Path(d), (name, damage))
                    assert target in line, (name, damage, line)
                    tally["refused"] += 1
                elif damage[0] == "foreign":
                    # another valid recording in its place (ours with another tool's channel
                    # added): its own result, whole
                    assert len(files) == 1 and not _leftovers(Path(d)), (name, damage)
                    if name != "identify":
                        read_recording(Path(d) / "out" / next(iter(files)))
                    tally["foreign read"] += 1
                elif name == "import_mcap":  # the log's sha256 differs: compare the signals
                    boom = read_recording(Path(d) / "out" / "r.mcap").boom
                    for k, v in intact_import.items():
                        np.testing.assert_array_equal(boom[k], v, err_msg=str(damage))
                    tally["same"] += 1
                else:  # digests: a diff of two recordings' bytes takes pytest minutes
                    assert (out, _digests(files)) == (
                        reference[name][1],
                        _digests(reference[name][3]),
                    ), (name, damage)
                    tally["same"] += 1

    check()
    print(f"\ndamaged recordings, MCAP logs and models: {LOG_EXAMPLES} cases, {tally}")
    assert tally["refused"] > tally["same"]


_LOG_GOOD = {
    "log": ["log.csv", "log.mcap", "bad.csv"],
    "map": ["map.toml", "mcap_map.toml", "bad_map.toml"],
    "path": ["imp.mcap", "bad.mcap", "log.mcap"],
    "model": ["model.toml", "bad_model.toml"],
    "out": ["out/x.mcap", "out/x.toml", "x.mcap", "imp.mcap", "log.mcap", "model.toml", "out"],
    "set": ["hydraulics.cylinder.bore_m=0.07", "hydraulics.pump.tau_s=0.03"],
    "window_s": ["0.3", "0.2", "5", "0"],
    "max_windows": ["3", "4", "400"],
    "horizon": ["1", "6", "10"],
    "m_eq_guess_kg": ["15000", "0", "-1"],
}


@st.composite
def _log_argv(draw: st.DrawFn) -> list[str]:
    commands = _commands()
    name = draw(st.sampled_from(["import", "identify", "observe"]))
    argv = [name]
    hostile = st.one_of(_garbage, _numbers, _paths, _sets)
    for a in commands[name]._actions:
        if a.option_strings == ["-h", "--help"]:
            continue
        good = _LOG_GOOD.get(a.dest, [])
        # hypothesis draws towards the first choices: the good values there, hostile last
        value = st.integers(0, 5).flatmap(
            lambda k, good=good: hostile if k == 5 or not good else st.sampled_from(good)
        )
        if not a.option_strings:
            if draw(st.integers(0, 9)) < 9:
                argv.append(draw(value))
            continue
        counts = [1, 1, 1, 0, 2] if a.required else [0, 1, 0, 2]
        for _ in range(draw(st.sampled_from(counts))):
            argv.append(draw(st.sampled_from(a.option_strings)))
            if a.nargs != 0:
                argv.append(draw(value))
    if draw(st.integers(0, 7)) == 7:
        argv.insert(draw(st.integers(1, len(argv))), draw(st.one_of(_garbage, st.just("--nope"))))
    return argv


def test_import_identify_observe_argument_vectors_end_in_exit_0_or_one_line_exit_2(
    measured_files: dict[str, bytes],
    tiny_recording: bytes,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Random argument vectors for the three commands, run for real on a good log, map,
    recording and model and on damaged ones beside them: exit 0, or exit 2 with one line and
    no traceback; a refused command changes no file (nothing half-written, no .partial)."""
    bad = {
        "bad.csv": _damaged_csv(measured_files["log.csv"], ("bad value", (0.5, 0.3), "nan")),
        "bad_map.toml": _damaged_map(
            measured_files["map.toml"].decode(), ("unit", "PA_psi", "PSI")
        ).encode(),
        "bad.mcap": measured_files["imp.mcap"][: len(measured_files["imp.mcap"]) // 2],
        "bad_model.toml": _damaged_model(measured_files["model.toml"], ("value", "tau_p_s", "-1")),
    }
    tally: dict[Any, int] = {}
    errors: list[str] = []

    def snapshot(d: Path) -> dict[str, bytes]:
        return {str(p.relative_to(d)): p.read_bytes() for p in d.rglob("*") if p.is_file()}

    @settings(FUZZ, max_examples=LOG_EXAMPLES)
    @given(argv=_log_argv())
    def check(argv: list[str]) -> None:
        with tempfile.TemporaryDirectory(dir=tmp_path) as d, _inside(Path(d)):
            _log_dir(Path(d), {**measured_files, **bad})
            _fixture_dir(Path(d), tiny_recording)
            (Path(d) / "out").mkdir()
            before = snapshot(Path(d))
            code, _, err = _call(argv, capsys)
            if code == 2:
                errors.append(_assert_one_line_error(err, argv))
                assert snapshot(Path(d)) == before, argv
            else:
                assert code == 0, (argv, code, err)
                assert "Traceback" not in err, (argv, err)
            assert not _leftovers(Path(d)), argv
        tally[code] = tally.get(code, 0) + 1

    check()
    print(f"\nimport/identify/observe argument vectors: {LOG_EXAMPLES} cases, {tally}")
    for line in errors[:60]:
        print("  ", line[:160])
    assert tally.get(0) and tally.get(2)


@pytest.mark.parametrize(
    "which, damage, fragments",
    [
        ("csv", ("drop column", 1), ["'PA_psi'", "not found", "columns"]),
        ("csv", ("bad value", (0.5, 0.2), "nan"), ["line ", "'PA_psi'", "nan", "allowed: finite"]),
        ("csv", ("bad value", (0.5, 0.5), "1e400"), ["line ", "inf", "allowed: finite"]),
        ("csv", ("bad value", (0.5, 0.0), "x"), ["line ", "'time_ms'", "'x' is not a number"]),
        ("csv", ("time backwards", 0.5), ["line ", "'time_ms'", "allowed: strictly increasing"]),
        ("csv", ("time repeated", 0.5), ["line ", "allowed: strictly increasing"]),
        ("csv", ("short row", 0.5), ["line ", "6 values; the header has 7"]),
        ("csv", ("time huge", "1e12"), ["spans 1e+09 s", "allowed: up to", "time_unit 'ms'"]),
        ("map", ("unit", "PA_psi", "PSI"), ["[signals.p_a_pa] unit 'PSI'", "allowed", "'psi'"]),
        ("map", ("unit", "stroke_mm", "mm2"), ["[signals.x_m] unit 'mm2'", "allowed", "'mm'"]),
        ("map", ("unit", "swash_pct", "%"), ["[signals.disp_m3] unit '%'", "'percent'"]),
        ("map", ("time unit", "msec"), ["time_unit 'msec'", "allowed", "'ms'"]),
        ("map", ("scale", "0"), ["scale = 0", "allowed: a finite number, not 0"]),
        ("map", ("kinematics", "phi = [1.0, 0.0]\nx = [0.0, 0.5]"), ["phi must be strictly"]),
    ],
)
def test_each_damaged_log_or_map_is_named_in_one_line(
    measured_files: dict[str, bytes],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    which: str,
    damage: tuple[Any, ...],
    fragments: list[str],
) -> None:
    """The fuzzed damages one by one, each with what its line must say."""
    _log_dir(tmp_path, measured_files)
    if which == "csv":
        (tmp_path / "log.csv").write_bytes(_damaged_csv(measured_files["log.csv"], damage))
    else:
        (tmp_path / "map.toml").write_text(
            _damaged_map(measured_files["map.toml"].decode(), damage)
        )
    code, _, err, files = _run_in(tmp_path, LOG_COMMANDS["import"], capsys)
    line = _assert_refused(code, err, files, tmp_path, damage)
    for fragment in fragments:
        assert fragment in line, (fragment, line)


def test_a_misspelt_map_key_is_refused_not_ignored(
    measured_files: dict[str, bytes], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``units = "psi"`` for ``unit``: ignored, it would read psi as Pa (a 6895x error)."""
    _log_dir(tmp_path, measured_files)
    text = measured_files["map.toml"].decode().replace('unit = "psi"', 'units = "psi"', 1)
    (tmp_path / "map.toml").write_text(text)
    code, _, err, files = _run_in(tmp_path, LOG_COMMANDS["import"], capsys)
    line = _assert_refused(code, err, files, tmp_path, "units")
    assert "[signals.p_a_pa] unknown key 'units'" in line and "'unit'" in line, line
    (tmp_path / "log.mcap").write_bytes(measured_files["imp.mcap"])
    argv = ["import", "log.mcap", "--map", "mcap_map.toml", "--out", "log.mcap"]
    code, _, err, files = _run_in(tmp_path, argv, capsys)
    assert "is the log itself" in _assert_refused(code, err, files, tmp_path, argv)
