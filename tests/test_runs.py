"""Headless runs: pump mode oscillation emerges (paper Fig. 3), recordings, bad input."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skidsteer.records.recording import BOOM_FIELDS, read_recording
from skidsteer.records.run_file import save_run
from skidsteer.run.params import RunParams
from skidsteer.run.scenarios import builtin, load_toml, names
from skidsteer.run.simulation import simulate
from skidsteer.signals import TF_BODIES

PAYLOADS_KG = [0.0, 100.0, 300.0, 600.0, 840.0]


@pytest.fixture(scope="module")
def lower_fast_runs():
    return {p: simulate("lower-fast", payload_kg=p) for p in PAYLOADS_KG}


# Whether the 0.5 s ramp makes the pump hunt: the empty bucket cycles; on the tyres 100 kg and
# more stay in IV (benchmarks/frame_cycle.py: 45 kg cycles, 150 kg does not).
CYCLES = {0.0: True, 100.0: False, 300.0: False, 600.0: False, 840.0: False}


@pytest.mark.parametrize("payload", PAYLOADS_KG)
def test_oscillation_at_the_light_end_only(lower_fast_runs, payload):
    run = lower_fast_runs[payload]
    switches = run.quadrant_switches()
    if CYCLES[payload]:
        assert switches >= 3, f"{payload} kg: only {switches} III<->IV switches"
    else:
        assert switches == 0, f"{payload} kg: {switches} III<->IV switches"
        assert run.boom["dp_pa"].min() > 0.0  # stays in quadrant IV throughout


def test_limit_cycle_swings_beyond_the_quadrant_iv_speed(lower_fast_runs):
    """Eq. 1: in III the pump imposes n V / (alpha A_p), 1/alpha more than in IV; inside the
    cycle the boom overshoots both (DESIGN section 4 item 3)."""
    run = lower_fast_runs[0.0]
    p = run.params.hydraulics
    b = run.boom
    v_iv = p.pump.speed_rev_s * p.pump.displacement_max_m3 / p.cylinder.piston_area_m2
    v_iii = v_iv / p.cylinder.area_ratio
    full = b["disp_cmd_m3"] <= -0.999 * p.pump.displacement_max_m3
    speed = -b["v_mps"][full]
    assert speed.max() > v_iii  # beyond the III plateau
    assert speed.min() < v_iv  # and below the IV plateau
    q = b["quadrant"][full]
    assert np.any(q == 3) and np.any(q == 4)
    # where the pump drives the boom in III it is faster than the IV plateau
    assert np.percentile(-b["v_mps"][full][q == 3], 90) > v_iv


def test_fast_ramp_forces_even_loaded_runs_to_pump():
    """DESIGN section 4 item 2: a 0.15 s ramp asks for more than gravity can give."""
    run = simulate(builtin("lower-fast", ramp_s=0.15), payload_kg=840.0)
    assert run.quadrant_switches() >= 1
    assert np.any(run.boom["quadrant"] == 3)


def test_run_summary_and_arrays(lower_fast_runs):
    run = lower_fast_runs[0.0]
    s = run.summary()
    for key in (
        "duration_s",
        "steps",
        "timestep_s",
        "wall_s",
        "quadrant_switches",
        "dp_min_pa",
        "dp_max_pa",
        "v_max_mps",
    ):
        assert key in s
    assert s["steps"] == len(run.boom["t_s"]) == round(s["duration_s"] / s["timestep_s"])
    assert s["quadrant_switches"] == run.quadrant_switches()
    assert np.all(np.diff(run.boom["t_s"]) > 0)


def test_recording_round_trip(lower_fast_runs, tmp_path):
    run = lower_fast_runs[100.0]
    path = save_run(run, tmp_path / "run.mcap")
    rec = read_recording(path)
    for name in BOOM_FIELDS:
        np.testing.assert_array_equal(
            rec.boom[name], run.boom[name].astype(rec.boom[name].dtype), err_msg=name
        )
    for name, values in run.observer.items():
        np.testing.assert_array_equal(rec.observer[name], values, err_msg=name)
    assert rec.metadata["name"] == "lower-fast"
    assert "hydraulics.bulk_modulus_pa" in rec.metadata["parameters"]
    assert b"<mujoco" in rec.attachments["skidsteer.xml"]
    assert rec.tf is not None and len(rec.tf[1]) == len(TF_BODIES)


def test_same_seed_same_bytes(tmp_path):
    overrides = {"sensors.pressure_noise_pa": 0.5e5, "sensors.command_noise": 0.01}
    a = save_run(simulate("hold", overrides=overrides, seed=7), tmp_path / "a.mcap")
    b = save_run(simulate("hold", overrides=overrides, seed=7), tmp_path / "b.mcap")
    c = save_run(simulate("hold", overrides=overrides, seed=8), tmp_path / "c.mcap")
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


def test_overrides_reach_the_physics():
    base = simulate("hold")
    stiff = simulate(
        "hold",
        overrides={
            "hydraulics.pump.cross_port_leakage_m3_s_pa": 0.0,
            "hydraulics.pump.case_drain_m3_s_pa": 0.0,
            "hydraulics.cylinder.internal_leakage_m3_s_pa": 0.0,
        },
    )
    # leakage lets the held boom creep; sealed it does not (over the second half, once the
    # boom has settled onto its seal's friction)
    half = len(base.boom["x_m"]) // 2
    creep = abs(base.boom["x_m"][-1] - base.boom["x_m"][half])
    assert creep > 5 * abs(stiff.boom["x_m"][-1] - stiff.boom["x_m"][half])


def test_every_builtin_runs_and_params_are_listed():
    assert {"raise-lower", "lower-fast", "hold", "lift-slow", "lower-slow"} <= set(names())
    rows = RunParams().rows()
    assert len({r.name for r in rows}) == len(rows)
    assert all(r.unit and r.source for r in rows)


def test_toml_scenario(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(
        'name = "mine"\nduration_s = 0.5\npayload_kg = 200.0\nstart_fraction = 0.5\n'
        "joystick = [[0.0, 0.0], [0.2, 0.5]]\n[overrides]\n"
        '"hydraulics.pump.tau_s" = 0.02\n'
    )
    sc = load_toml(f)
    assert sc.payload_kg == 200.0 and sc.overrides == {"hydraulics.pump.tau_s": 0.02}
    run = simulate(sc)
    assert run.params.hydraulics.pump.tau_s == 0.02
    assert run.boom["v_mps"][-1] > 0.0  # it lifts


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "skidsteer.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_cli_run_json_and_plot(tmp_path):
    out = tmp_path / "r.mcap"
    res = _cli("run", "hold", "--payload-kg", "200", "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr
    import json

    summary = json.loads(res.stdout)
    for key in (
        "path",
        "duration_s",
        "steps",
        "timestep_s",
        "wall_s",
        "quadrant_switches",
        "dp_min_pa",
        "dp_max_pa",
        "v_max_mps",
    ):
        assert key in summary
    assert out.is_file() and not list(tmp_path.glob("*.partial"))
    png = tmp_path / "r.png"
    res = _cli("plot", str(out), "--out", str(png))
    assert res.returncode == 0, res.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "args, needle",
    [
        (["run", "no-such-scenario"], "unknown scenario"),
        (["run", "hold", "--payload-kg", "-10"], "payload"),
        (["run", "hold", "--set", "hydraulics.pump.tau_s"], "NAME=VALUE"),
        (["run", "hold", "--set", "hydraulics.pump.colour=3"], "unknown parameter"),
        (["run", "hold", "--set", "hydraulics.pump.tau_s=-1"], "allowed range"),
        (["run", "hold", "--set", "hydraulics.pump.tau_s=abc"], "not a number"),
        (["run", "hold", "--out", "/nonexistent-dir/x.mcap"], "does not exist"),
        (["run", "hold", "--out", "x.txt"], ".mcap"),
        (["run", "BROKEN"], "TOML"),
        (["run", "hold", "--set", "scenario.ramp_s=0.2"], "has no joystick ramp"),
    ],
)
def test_cli_bad_input_exit_2_and_nothing_written(tmp_path, args, needle):
    broken = tmp_path / "broken.toml"
    broken.write_text("duration_s = [unclosed\n")
    args = [str(broken) if a == "BROKEN" else a for a in args]
    res = _cli(*args, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert needle in lines[0]
    assert not list(tmp_path.rglob("*.mcap*")), "a recording was left behind"


def test_unwritable_out_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        res = _cli("run", "hold", "--out", str(ro / "x.mcap"))
        if res.returncode == 0:  # running as root ignores permissions
            pytest.skip("directory permissions are not enforced for this user (root)")
        assert res.returncode == 2
        assert "not writable" in res.stderr
    finally:
        ro.chmod(0o700)
    assert not list(ro.iterdir())


def test_out_directory_that_is_a_file(tmp_path):
    """An unusable output directory that root cannot bypass: a regular file in its place."""
    plain = tmp_path / "plain"
    plain.write_text("not a directory")
    res = _cli("run", "hold", "--out", str(plain / "x.mcap"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert "plain" in lines[0]
    assert plain.read_text() == "not a directory"
    assert not list(tmp_path.rglob("*.mcap*"))


def test_default_output_path(tmp_path):
    res = _cli("run", "hold", "--payload-kg", "50", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "recordings" / "hold_50kg.mcap").is_file()
    assert Path(tmp_path / "recordings").is_dir()


def test_tf_poses_are_at_their_stamps():
    """The /tf boom rotation equals the logged boom angle at the same instant (MuJoCo's poses
    between steps are from the step's start; the loop brings them to t_k)."""
    run = simulate("lower-fast", payload_kg=0.0)
    b = run.boom
    idx = np.searchsorted(b["t_s"], run.tf_t_s)
    q = run.tf_quat_wxyz[:, 0]  # boom: a rotation about the pivot's axis (world -y)
    angle = -2.0 * np.arctan2(q[:, 2], q[:, 0])
    # phi is the boom's angle on the frame, which pitches about the same axis
    np.testing.assert_allclose(angle, b["phi_rad"][idx] + b["frame_pitch_rad"][idx], atol=1e-12)


@pytest.mark.parametrize("command", ["plot", "score", "view"])
def test_cli_unreadable_recording_exit_2(tmp_path, command):
    """A truncated or foreign file: one line naming it, exit 2, nothing written."""
    good = tmp_path / "good.mcap"
    assert _cli("run", "hold", "--out", str(good)).returncode == 0
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(good.read_bytes()[:5000])
    extra = {
        "plot": ["--out", str(tmp_path / "p.png")],
        "view": ["--save", str(tmp_path / "v.rrd")],
    }
    res = _cli(command, str(bad), *extra.get(command, []))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "not a readable MCAP recording" in lines[0], res.stderr
    assert not list(tmp_path.glob("p.png*")) and not list(tmp_path.glob("v.rrd*"))


def test_cli_score_json_with_crossings(tmp_path):
    """The lead table holds plain JSON values (it held numpy bools and failed to print)."""
    import json

    rec = tmp_path / "lf.mcap"
    assert _cli("run", "lower-fast", "--out", str(rec)).returncode == 0
    res = _cli("score", str(rec), "--json")
    assert res.returncode == 0, res.stderr
    crossings = json.loads(res.stdout)["observer"]["crossings"]
    assert len(crossings) >= 10 and all(isinstance(c["first"], bool) for c in crossings)


def test_cli_export_csv_equals_the_run(tmp_path):
    """`skidsteer export`: one CSV per channel, columns named as the recording's fields, the
    values of the run to 10 significant digits."""
    rec = tmp_path / "h.mcap"
    assert _cli("run", "hold", "--payload-kg", "200", "--out", str(rec)).returncode == 0
    res = _cli("export", str(rec), "--out", str(tmp_path / "h"))
    assert res.returncode == 0, res.stderr
    boom = np.genfromtxt(tmp_path / "h.boom.csv", delimiter=",", names=True)
    run = simulate("hold", payload_kg=200.0)
    np.testing.assert_allclose(boom["p_a_pa"], run.boom["p_a_pa"], rtol=1e-9)
    np.testing.assert_allclose(boom["t_s"], run.boom["t_s"], atol=1e-12)
    obs = np.genfromtxt(tmp_path / "h.observer.csv", delimiter=",", names=True)
    assert len(obs) == len(run.observer["t_s"])
    assert not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("out", ["csv/", "csv"])
def test_cli_export_into_a_directory(tmp_path, out):
    """`--out DIR/` (or an existing DIR) writes DIR/NAME.boom.csv, named after the recording;
    a directory that does not exist is refused, nothing written."""
    rec = tmp_path / "h.mcap"
    assert _cli("run", "hold", "--out", str(rec)).returncode == 0
    (tmp_path / "csv").mkdir()
    res = _cli("export", str(rec), "--out", str(tmp_path / out))
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in (tmp_path / "csv").iterdir()) == [
        "h.boom.csv",
        "h.observer.csv",
    ]
    res = _cli("export", str(rec), "--out", str(tmp_path / "absent") + "/")
    assert res.returncode == 2 and "does not exist" in res.stderr
    assert not (tmp_path / "absent").exists()


@pytest.mark.parametrize("name", ["../../evil", "/tmp/abs_evil", "a.b", "", "x" * 65, "sp ace"])
def test_scenario_names_are_names(tmp_path, name):
    """A scenario file's name becomes the recording's file name: letters, digits, - and _."""
    toml = tmp_path / "s.toml"
    toml.write_text(f'name = "{name}"\nduration_s = 0.1\njoystick = [[0.0, 0.0]]\n')
    res = _cli("run", str(toml), cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "letters, digits" in lines[0] and "Traceback" not in res.stderr
    assert not list(tmp_path.parent.rglob("*evil*"))
    assert not list(tmp_path.rglob("*.mcap*"))


def test_json_output_is_valid_json_where_a_figure_is_undefined():
    """lower-slow never reaches the steady window: its swing is undefined, written as null."""
    import json

    res = _cli("compare", "lower-slow", "--payload-kg", "0", "--json")
    assert res.returncode == 0, res.stderr
    assert "NaN" not in res.stdout
    rows = json.loads(res.stdout)  # the strict parser refuses NaN
    assert rows[0]["p2p_mps"] is None


def test_ctrl_c_ends_with_130_and_one_line(tmp_path):
    """SIGINT once the sweep has said it started (its first line, printed when the work
    begins; 168 runs take some seconds more): exit 130, one line, nothing written. The child
    gets SIGINT at its default disposition: started from a background job (a shell's ``&``,
    nohup) it would inherit SIG_IGN, Python would keep it, and the sweep would not stop."""
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "skidsteer.cli", "sweep", "lower-fast", "--payload-kg"]
        + [",".join(str(k) for k in range(0, 840, 5))]
        + ["--out", str(tmp_path / "s")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    first = proc.stderr.readline()  # blocks until the command's own sign of having started
    assert first == "sweep lower-fast: 168 payloads\n", first
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=120)
    err = first + rest
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().splitlines()[-1] == "skidsteer: interrupted"  # after the progress lines
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "args, target",
    [
        (["run", "hold", "--out", "{d}/x.mcap"], "x.mcap"),
        (["sweep", "hold", "--payload-kg", "0", "--out", "{d}/s"], "s.csv"),
        (["tradeoff", "--sensors", "ideal", "--out", "{d}/t"], "t.csv"),
        (["analyze", "--plot", "{d}/f.png"], "f.png"),
    ],
)
def test_output_targets_that_are_directories(tmp_path, args, target):
    """Checked before any work: one line, exit 2, nothing written, the directory untouched."""
    (tmp_path / target).mkdir()
    res = _cli(*[a.format(d=tmp_path) for a in args])
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert "is a directory" in lines[-1] and "Traceback" not in res.stderr
    assert not list(tmp_path.rglob("*.partial*"))
    assert (tmp_path / target).is_dir() and not list((tmp_path / target).iterdir())


def test_unwritable_directory_as_any_user(tmp_path, monkeypatch, capsys):
    """The not-writable branch, reached even as root (os.access answers as a user would)."""
    import os

    from skidsteer import cli

    monkeypatch.setattr(os, "access", lambda path, mode: False)
    assert cli.main(["run", "hold", "--out", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not writable" in err[0]
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "line, needle",
    [
        ('payload_kg = "heavy"', "payload_kg='heavy' is not a number"),
        ("duration_s = true", "duration_s=True is not a number"),
        ('[overrides]\n"hydraulics.pump.tau_s" = "fast"', "overrides.hydraulics.pump.tau_s='fast'"),
    ],
)
def test_toml_type_errors_name_the_key(tmp_path, line, needle):
    toml = tmp_path / "s.toml"
    base = "duration_s = 1.0\njoystick = [[0.0, 0.0]]\n" if "duration_s" not in line else ""
    base += "joystick = [[0.0, 0.0]]\n" if "duration_s" in line else ""
    toml.write_text(base + line + "\n")
    res = _cli("run", str(toml), cwd=tmp_path)
    assert res.returncode == 2
    assert needle in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_info_points_out_of_range_says_the_range():
    res = _cli("info", "--points", "5")
    assert res.returncode == 2
    assert "allowed 9 to 100" in res.stderr and len(res.stderr) < 300


def test_package_has_a_version():
    import skidsteer

    assert skidsteer.__version__.count(".") >= 2


def test_a_run_too_large_is_refused_before_it_starts(tmp_path):
    """A mistyped timestep (1 ns: 2e9 steps, some 340 GB) is refused with its size and the
    flag, in a second, nothing written."""
    res = _cli("run", "hold", "--set", "simulation.timestep_s=1e-9", cwd=tmp_path)
    assert res.returncode == 2
    line = res.stderr.strip()
    assert "2e+09 steps" in line and "--allow-large" in line and "\n" not in line
    assert not list(tmp_path.rglob("*.mcap*"))


def test_every_option_says_what_it_is():
    import argparse

    from skidsteer.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        for action in parser._actions:
            if action.option_strings and action.option_strings != ["-h", "--help"]:
                assert action.help, (name, action.option_strings)


def test_a_run_reports_its_progress_once_per_simulated_second():
    import dataclasses as dc

    from skidsteer.run.scenarios import resolve

    seen: list[float] = []
    sc = dc.replace(resolve("hold"), duration_s=3.5)
    simulate(sc, progress=seen.append)
    assert seen == sorted(seen) and len(seen) == 4  # at 0, 1, 2 and 3 s
    assert seen[0] == 0.0 and seen[-1] == pytest.approx(3.0 / 3.5)


def test_every_command_prints_its_help_and_the_version(capsys):
    from skidsteer.cli import build_parser, main

    sub = next(a for a in build_parser()._actions if hasattr(a, "choices") and a.choices)
    for name in sub.choices:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0, name
        assert "usage: skidsteer" in capsys.readouterr().out, name
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("skidsteer 0.")


def test_the_help_imports_no_physics_and_the_program_skips_mujoco_s_gl():
    """``skidsteer --help`` and every command's parser build without MuJoCo, numba or scipy
    (their defaults are parsed only when used); the program turns MuJoCo's OpenGL off unless
    MUJOCO_GL says otherwise."""
    import os
    import subprocess
    import sys

    check = (
        "import os, sys\n"
        "from skidsteer import cli\n"
        "cli.main = lambda: print(os.environ.get('MUJOCO_GL'), "
        "[m for m in ('mujoco', 'numba', 'scipy') if m in sys.modules]) or 0\n"
        "cli.build_parser().format_help()\n"
        "cli.entry()\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run(
        [sys.executable, "-c", check], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.stdout.split("\n")[0] == "disable []", out.stdout + out.stderr
    env["MUJOCO_GL"] = "egl"
    out = subprocess.run(
        [sys.executable, "-c", check], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.stdout.split("\n")[0] == "egl []", out.stdout + out.stderr


def test_an_interrupt_during_progress_gets_a_line_of_its_own(capsys, monkeypatch):
    from skidsteer import cli
    from skidsteer.cli import common, runs

    def interrupted(*args, **kwargs):
        runs._run_progress(0.5)
        raise KeyboardInterrupt

    monkeypatch.setattr("skidsteer.run.simulation.simulate", interrupted)
    monkeypatch.setattr(runs, "LONG_RUN_STEPS", 0)
    assert cli.main(["run", "hold", "--out", "/tmp/never.mcap"]) == 130
    err = capsys.readouterr().err
    assert err.endswith("\nskidsteer: interrupted\n"), err
    common._PROGRESS.open = False
