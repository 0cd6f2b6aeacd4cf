"""Hostile input, fuzzed: every argument vector ends in exit 0 or in exit 2 with one line on
stderr; a damaged recording is refused in one line or gives exactly the intact file's output;
a full disk or a file system out of inodes costs nothing that was already on it.

The fuzz tests draw the same cases on every run (``derandomize``), and print how many they
tried (``pytest -s``).
"""

from __future__ import annotations

import argparse
import contextlib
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

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skidsteer import cli
from skidsteer.recording import read_recording

CLI_EXAMPLES = 150
RECORDING_EXAMPLES = 150
FUZZ = settings(
    max_examples=CLI_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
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
    from skidsteer.params import RunParams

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
    import skidsteer.batch
    import skidsteer.design_map
    import skidsteer.roc
    import skidsteer.simulation
    import skidsteer.viewer

    for module, name in [
        (skidsteer.simulation, "simulate"),
        (skidsteer.batch, "sweep"),
        (skidsteer.roc, "roc_table"),
        (skidsteer.design_map, "run_map"),
        (observer.analysis, "analysis_report"),
        (skidsteer.viewer, "recording_to_rerun"),
        (skidsteer.viewer, "view_recording"),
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

    assert (cli.ANALYZE_PAYLOAD_KG, cli.ANALYZE_PHI_RAD) == (NOMINAL_PAYLOAD_KG, NOMINAL_PHI_RAD)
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
