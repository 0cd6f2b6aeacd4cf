"""A run whose physics fails, or whose numbers are not finite, is refused in one line: exit 2,
nothing written, no MUJOCO_LOG.TXT in the user's directory, no traceback."""

from __future__ import annotations

import gc
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from skidsteer.run.guard import PhysicsGuard, RunError, check_finite

FAILING = [
    # the settings that ran to NaN, overflow or an exception inside the callback: each is now
    # outside its parameter's range (a value that can only produce garbage) or, within it,
    # caught by the run's guard
    "hydraulics.pocv.spring_span_pa=1e-300",
    "hydraulics.pocv.stop_span_pa=1e100",
    "hydraulics.pocv.stop_span_pa=2e11",
    "hydraulics.pump.displacement_max_m3=1e-300",
    "hydraulics.relief.conductance_m3_s_pa=1e300",
    "hydraulics.pocv.laminar_pa=1e-300",
]


@pytest.mark.parametrize("setting", FAILING)
def test_a_setting_that_gives_garbage_is_refused_in_one_line(tmp_path, setting):
    cmd = [sys.executable, "-m", "skidsteer.cli", "run", "lower-fast", "--out", "x.mcap"]
    res = subprocess.run(
        [*cmd, "--set", setting], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 2, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("skidsteer: error:"), res.stderr[-2000:]
    assert setting.split("=")[0] in lines[0] or "physics failed" in lines[0]
    assert list(tmp_path.iterdir()) == []  # no recording, no partial, no MUJOCO_LOG.TXT


def test_a_run_whose_physics_fails_names_the_time_and_records_nothing(monkeypatch):
    """The guard inside the run loop, end to end: an exception a callback could only print
    (as numba does), raised while MuJoCo steps past 0.5 s, ends the run with a RunError."""
    from skidsteer.run.simulation import simulate

    real = mujoco.mj_step

    def failing_step(m, d, nstep=1):
        real(m, d, nstep=nstep)
        if d.time > 0.5:
            _RaisesWhenCollected()
            gc.collect()

    monkeypatch.setattr(mujoco, "mj_step", failing_step)
    with pytest.raises(RunError, match=r"hold: the physics failed by t = 0.5[0-9]* s .*callback"):
        simulate("hold")


def test_noise_beyond_the_sensor_is_refused_before_the_run(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "skidsteer.cli", "run", "lower-fast", "--sensors", "realistic"]
        + ["--set", "sensors.displacement_noise_m3=1e300", "--out", "x.mcap"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "skidsteer: error: --set 'sensors.displacement_noise_m3=1e300': "
        "SensorParams.displacement_noise_m3=1e+300 is outside the allowed range "
        "[0, 2.8e-05] [m^3/rev]"
    ]


def test_check_finite_names_the_first_bad_signal_and_its_time():
    t = np.arange(5) * 0.1
    boom = {"t_s": t, "dp_pa": np.array([1.0, 2.0, 3.0, 4.0, 5.0])}
    obs = {"t_s": t[:3], "alarm": np.array([True, False, True]), "x": np.array([0.0, np.inf, 1])}
    check_finite("run", {"boom": boom})  # finite: no error
    with pytest.raises(RunError, match=r"run: observer signal x is inf at t = 0.1 s \(1 of 3"):
        check_finite("run", {"boom": boom, "observer": obs})
    boom["dp_pa"][3:] = np.nan
    with pytest.raises(RunError, match=r"boom signal dp_pa is nan at t = 0.3 s \(2 of 5"):
        check_finite("run", {"boom": boom, "observer": obs})


class _RaisesWhenCollected:
    def __del__(self) -> None:
        raise ZeroDivisionError("in a callback")


def test_the_guard_catches_an_exception_python_could_only_print():
    before = sys.unraisablehook
    with PhysicsGuard("hold", 1e-3) as guard:
        guard.check(0.0)  # nothing yet
        _RaisesWhenCollected()
        gc.collect()
        with pytest.raises(RunError, match=r"hold: .* by t = 0.5 s .*ZeroDivisionError: in a"):
            guard.check(0.5)
    assert sys.unraisablehook is before


def test_the_guard_takes_mujocos_warnings_and_no_log_file_is_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint/><geom size="1"/></body></worldbody></mujoco>'
    )
    d = mujoco.MjData(m)
    d.qvel[0] = np.nan
    previous = mujoco.get_mju_user_warning()
    with PhysicsGuard("toy", 2e-3) as guard:
        mujoco.mj_step(m, d)
        with pytest.raises(RunError, match=r"MuJoCo: Nan, Inf or huge value in QVEL"):
            guard.check(d.time)
    assert mujoco.get_mju_user_warning() is previous
    assert list(tmp_path.iterdir()) == []


def test_the_budget_refuses_by_each_limit_and_names_the_figures():
    from skidsteer.run import budget as b
    from skidsteer.run.budget import BudgetError, check_budget

    check_budget("ok", 3000, runs=841, at_once=841)  # the default sweep of every kilogram
    with pytest.raises(BudgetError, match=r"2e\+09 steps a run \(limit 1e\+07\)"):
        check_budget("x", 2e9)
    steps = b.MAX_MEMORY_BYTES / b.STEP_MEMORY_BYTES / 10 * 1.01  # ten runs just past memory
    with pytest.raises(BudgetError, match=r"GB of memory for 10 runs at once"):
        check_budget("x", steps, runs=10, at_once=10)
    check_budget("x", steps, runs=10, at_once=9)  # nine at once fit
    disk = b.MAX_RECORDING_BYTES / b.RECORDING_BYTES_PER_STEP * 1.01
    with pytest.raises(BudgetError, match="GB of recording"):
        check_budget("x", disk, recorded=1)
    with pytest.raises(BudgetError) as unrecorded:  # too long a run, but nothing is written
        check_budget("x", disk, recorded=0)
    assert "recording" not in str(unrecorded.value)
    runs = int(b.MAX_TOTAL_STEPS / 3000) + 1
    with pytest.raises(BudgetError, match=rf"{runs} runs, .* steps in all"):
        check_budget("x", 3000, runs=runs)
    check_budget("x", 2e9, runs=10**9, at_once=10**9, recorded=10**9, allow_large=True)


@pytest.mark.parametrize(
    "args, named",
    [
        (["map", "lower-fast", "--speed", "0.01:1:0.0001", "--payload-kg", "0:840:1"], "h "),
        (["map", "lower-fast", "--vary", "hydraulics.pump.tau_s=0.001:1:0.001"], "1000 panels"),
        (
            [
                "sweep",
                "lower-fast",
                "--payload-kg",
                "0:840:1",
                "--set",
                "simulation.timestep_s=1e-4",
            ],
            "GB of memory for 841 runs",
        ),
        (["tradeoff", "--seeds", "1,1,2"], "each seed at most once"),
    ],
)
def test_work_beyond_the_budget_is_refused_before_it_starts(tmp_path, args, named):
    res = subprocess.run(
        [sys.executable, "-m", "skidsteer.cli", *args, "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 2 and named in res.stderr, res.stderr[-2000:]
    assert len(res.stderr.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_parameter_files_that_cannot_be_one_are_refused(tmp_path):
    """A FIFO (reading it would block), a directory, a huge file and a deeply nested one."""
    import os

    from hydraulics.parameters import MAX_TOML_BYTES, ParameterFileError, read_toml

    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    (tmp_path / "dir.toml").mkdir()
    (tmp_path / "big.toml").write_text("# " + "x" * MAX_TOML_BYTES + "\n")
    (tmp_path / "deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    (tmp_path / "ok.toml").write_text("a = [[1]]\n")
    for name, named in [
        ("fifo.toml", "not a regular file"),
        ("dir.toml", "not a regular file"),
        ("big.toml", f"at most {MAX_TOML_BYTES} bytes"),
        ("deep.toml", "nested too deeply"),
    ]:
        with pytest.raises(ParameterFileError, match=named):
            read_toml(tmp_path / name, "scenario file")
    assert read_toml(tmp_path / "ok.toml", "scenario file") == {"a": [[1]]}
    # a model file that is a FIFO is named as one, not as missing
    (tmp_path / "rec.mcap").write_bytes(b"not read")
    observe = ["observe", "rec.mcap", "--model", str(fifo), "--out", "out.mcap"]
    for args in (["run", str(fifo)], ["run", str(tmp_path / "deep.toml")], observe):
        res = subprocess.run(
            [sys.executable, "-m", "skidsteer.cli", *args],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=tmp_path,
        )
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "--model" in res.stderr and "not a regular file" in res.stderr, res.stderr


@pytest.mark.parametrize("reader", ["scenario", "map", "model"])
def test_toml_readers_fuzzed_with_nesting_and_size_extremes(tmp_path, reader):
    """Every reader, on nesting from 1 to 50,000 levels (arrays or inline tables), keys of up to
    a megabyte and garbage: a value or its own one-line error, never a RecursionError."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from hydraulics.parameters import ParameterFileError
    from observer.identification import IdentificationError, read_model
    from skidsteer.records.logs import LogError, read_map
    from skidsteer.run.scenarios import load_toml

    read, errors = {
        "scenario": (load_toml, (ValueError,)),
        "map": (read_map, (LogError,)),
        "model": (read_model, (IdentificationError,)),
    }[reader]
    path = tmp_path / "f.toml"

    def nested(depth: int, kind: str) -> str:
        if kind == "array":
            return "[" * depth + "1" + "]" * depth
        return "{a = " * depth + "1" + "}" * depth

    @settings(max_examples=25, deadline=None)
    @given(
        depth=st.sampled_from([1, 10, 100, 1000, 5000, 50_000]),
        kind=st.sampled_from(["array", "table"]),
        key_len=st.sampled_from([1, 1000, 999_990]),
        junk=st.text(max_size=50),
    )
    def one(depth, kind, key_len, junk):
        path.write_text(f"{'k' * key_len} = {nested(depth, kind)}\n{junk}\n")
        try:
            read(path)
        except errors as exc:
            assert "\n" not in str(exc) and not isinstance(exc, RecursionError)
        except ParameterFileError:
            pass

    one()


def test_a_log_with_a_column_twice_is_refused(tmp_path):
    from skidsteer.records.logs import LogError, read_table

    log = tmp_path / "log.csv"
    log.write_text("t_s,PA_psi,PA_psi\n0.0,100,0\n0.005,101,0\n")
    with pytest.raises(LogError, match=r"column\(s\) \['PA_psi'\] appear more than once"):
        read_table(log, None)  # a CSV needs no map to be read


def test_a_hand_edited_map_table_is_refused(tmp_path):
    from skidsteer.studies import design_map as dm

    row = dict.fromkeys(dm.COLUMNS, 0.0)
    row.update(inputs="x", scenario="lower-fast", controller="baseline", panel="nominal")
    row.update(vary_name="", speed=1.0, payload_kg=0.0, quadrant_switches=12, oscillating=1)
    table = tmp_path / "map.csv"
    dm._write_table([row], table)
    assert dm.read_table(table)[0][0]["oscillating"] == 1
    for edit, named in [
        ({"oscillating": 7}, "oscillating=7 does not follow from quadrant_switches=12"),
        ({"quadrant_switches": 1}, "oscillating=1 does not follow from quadrant_switches=1"),
        ({"quadrant_switches": -3, "oscillating": 0}, "quadrant_switches=-3 is negative"),
        ({"controller": "pid"}, "controller='pid' is neither"),
        ({"speed": 3.0}, "speed=3 or payload_kg=0 is out of range"),
    ]:
        dm._write_table([{**row, **edit}], table)
        with pytest.raises(dm.MapTableError, match=named):
            dm.read_table(table)


def test_run_view_without_a_display_is_refused_before_the_run(tmp_path):
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = subprocess.run(
        [sys.executable, "-m", "skidsteer.cli", "run", "hold", "--view", "--out", "v.mcap"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 2 and "--view: no display" in res.stderr
    assert list(tmp_path.iterdir()) == []  # refused before the run: nothing recorded


@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
def test_identify_on_a_hold_reports_what_the_log_cannot_contain(tmp_path, sensors):
    """At rest V is held at zero: the log holds nothing of tau_p or m_eq (the boom does not
    move), so both are reported unexcited and held at the specification, however small the
    residual (with ideal sensors it is nearly zero). The plant is another than the model's."""
    import json

    run = [sys.executable, "-m", "skidsteer.cli", "run", "hold", "--out", "hold.mcap"]
    run += ["--sensors", sensors, "--plant-set", "hydraulics.pump.tau_s=0.08"]
    run += ["--plant-set", "hydraulics.bulk_modulus_pa=0.8e9"]
    subprocess.run(run, cwd=tmp_path, check=True, capture_output=True, timeout=600)
    res = subprocess.run(
        [sys.executable, "-m", "skidsteer.cli", "identify", "hold.mcap", "--out", "m.toml"]
        + ["--json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    model = json.loads(res.stdout)
    from hydraulics.circuit import HydraulicParams
    from observer.linear_model import TABLE1_M_EQ_KG

    spec = HydraulicParams()
    for name, held_at in (("tau_p_s", spec.pump.tau_s), ("m_eq_kg", TABLE1_M_EQ_KG)):
        assert model["excited"][name] is False, model
        assert model["values"][name] == pytest.approx(held_at, rel=1e-12)
        assert any(w.startswith(f"{name}: the log does not excite it") for w in model["warnings"])
