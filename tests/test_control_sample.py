"""The run loop's compiled control sample is the Python objects' sample, bit for bit.

The loop runs sensors, controller, observer, governor and baselines of every machine in one
numba call (skidsteer/run/control_sample.py). Here the same run is replayed sample by sample with
the single-machine Python objects: the streaming PredictiveObserver, the controllers, the
reference delay line (a deque) and the sensor model, on the measurements the run recorded. Every
recorded observer column must come out with the same bits, and the measurements must be the
sensor model applied to the plant's truth at that sample.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from observer.predictive import PredictiveObserver
from skidsteer.run.control import (
    BaselineVelocityController,
    PredictiveVelocityController,
    samples,
)
from skidsteer.run.sensors import SensorArray, sensor_overrides, sensor_reading
from skidsteer.run.simulation import kinematic_schedule, simulate

REALISTIC = sensor_overrides("realistic")

CASES = {
    "baseline, ideal sensors": ("lower-fast", 0.0, "baseline", {}),
    "baseline, joystick noise": ("lower-fast", 0.0, "baseline", {"sensors.command_noise": 0.03}),
    "predictive, realistic sensors": ("lower-fast", 100.0, "predictive", REALISTIC),
    "predictive, scheduled, joystick noise, short reference delay": (
        "lift-lower",
        0.0,
        "predictive",
        {
            **REALISTIC,
            "observer.scheduled": 1,
            "sensors.command_noise": 0.03,
            "control.reference_delay_s": 0.02,
            "predictive.dwell_s": 0.05,
        },
    ),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    scenario, payload, controller, overrides = CASES[request.param]
    return simulate(scenario, payload, overrides, seed=11, controller=controller)


def _replay(run):
    """The observer channel from the Python objects, on the run's recorded measurements."""
    rp = run.params
    o = run.observer
    hp = rp.hydraulics
    predictive = run.extra["controller"] == "predictive"
    ctl = (
        PredictiveVelocityController(hp, rp.control, rp.predictive)
        if predictive
        else BaselineVelocityController(hp, rp.control)
    )
    scheduled = rp.observer.scheduled
    obs = PredictiveObserver(hp, rp.observer, kinematic_schedule() if scheduled else None)
    n_ref = samples(rp.control.reference_delay_s, rp.control.period_s)
    ref = deque([0.0] * n_ref)  # the reference delay line, oldest first
    ctl_every = samples(rp.control.period_s, rp.simulation.timestep_s)
    n_obs = len(o["t_s"])
    sensors = SensorArray(rp.sensors, [run.seed], n_obs)
    joystick = run.boom["operator_cmd"][::ctl_every]
    n = obs.n
    out = {k: np.empty(n_obs) for k in ("dp_pred_pa", "held", "ramped", "dp_hat", "load", "cmd")}
    u_prev = 0.0
    for i in range(n_obs):
        y0, y1, y2 = (float(o[k][i]) for k in ("disp_meas_m3", "p_a_meas_pa", "p_b_meas_pa"))
        if i == 0:
            obs.reset(np.array([y0, y1, y2]))
        ref.append(float(np.ravel(sensors.joystick(i, joystick[i]))[0]))
        u_delayed = ref.popleft()
        planned, queued = ctl.plan_m3(u_delayed, list(ref), obs.load_hat_n, y2)
        future = (queued + [queued[-1] if queued else planned] * n)[: n - 1]
        x_m = float(o["x_meas_m"][i]) if scheduled else None
        pred = obs.update_floats(y0, y1, y2, planned, future, x_m)
        applied = planned
        if predictive:
            applied = ctl.govern_m3(planned, y1 - y2, pred)
            if applied != planned:
                obs.apply_input(applied - planned)
        out["held"][i], out["ramped"][i] = obs.baselines(applied, u_prev)
        u_prev = applied
        out["dp_pred_pa"][i] = pred
        out["dp_hat"][i] = obs.dp_hat_pa
        out["load"][i] = obs.load_hat_n
        out["cmd"][i] = applied
    return out


def test_the_compiled_sample_is_the_python_objects_sample(case):
    o = case.observer
    py = _replay(case)
    for mine, theirs in (
        ("dp_pred_pa", "dp_pred_pa"),
        ("held", "dp_pred_held_input_pa"),
        ("ramped", "dp_pred_ramped_input_pa"),
        ("dp_hat", "dp_hat_pa"),
        ("load", "load_force_hat_n"),
        ("cmd", "disp_applied_m3"),
    ):
        np.testing.assert_array_equal(py[mine], o[theirs], err_msg=theirs)
    # and the command the plant saw is that one, held over the sample
    ctl_every = samples(case.params.control.period_s, case.params.simulation.timestep_s)
    np.testing.assert_array_equal(case.boom["disp_cmd_m3"][::ctl_every], o["disp_applied_m3"])


def test_the_sensors_read_the_plant_at_their_sample(case):
    """y = the sensor model of the truth entering the sample's first step (V, p_A, p_B); the
    position as MuJoCo last computed it, at the start of the step before (1 ms old)."""
    rp = case.params
    ctl_every = samples(rp.control.period_s, rp.simulation.timestep_s)
    o, b = case.observer, case.boom
    n_obs = len(o["t_s"])
    k = np.arange(n_obs) * ctl_every
    sensors = SensorArray(rp.sensors, [case.seed], n_obs)
    n = sensors.draws[0] if sensors.noisy else np.zeros((n_obs, 4))
    expected = sensor_reading(
        b["disp_m3"][k],
        b["p_a_pa"][k],
        b["p_b_pa"][k],
        b["x_m"][np.maximum(k - 1, 0)],
        n[:, 0],
        n[:, 1],
        n[:, 2],
        n[:, 3],
        sensors.constants(),
    )
    for name, want in zip(("disp_meas_m3", "p_a_meas_pa", "p_b_meas_pa", "x_meas_m"), expected):
        np.testing.assert_array_equal(o[name], want, err_msg=name)
    np.testing.assert_array_equal(o["dp_meas_pa"], o["p_a_meas_pa"] - o["p_b_meas_pa"])
    if sensors.noisy:  # the noise is there, and at the configured level
        resid = o["p_a_meas_pa"] - b["p_a_pa"][k]
        assert 0.8 < np.std(resid) / rp.sensors.pressure_noise_pa < 1.2


def _route_arrays(n_machines, n_steps, ctl_every, tf_every, n_transport, hand_on):
    """Every array of the control callback's route, the sample's at their smallest: the
    events below run with the sample left to the loop (C_SAMPLE 0)."""
    from skidsteer.run import control_callback as cc

    rng = np.random.default_rng(7)
    n_tf = (n_steps + tf_every - 1) // tf_every
    n_obs = (n_steps + ctl_every - 1) // ctl_every
    clock = np.zeros(cc.C_SIZE, dtype=np.int64)
    clock[cc.C_N_STEPS], clock[cc.C_CTL_EVERY] = n_steps, ctl_every
    clock[cc.C_TF_EVERY], clock[cc.C_N_TRANSPORT] = tf_every, n_transport
    clock[cc.C_HAND_ON], clock[cc.C_HAND_COL] = hand_on, 1
    zeros = {"f1": np.zeros(1), "f2": np.zeros((1, 1)), "f3": np.zeros((1, 1, 1))}
    zeros.update(i1=np.zeros(1, dtype=np.int64), i2=np.zeros((1, 1), dtype=np.int64))
    arrays = {name: zeros[kind].copy() for name, kind in cc.ARRAY_KINDS if kind != "f4"}
    arrays.update(
        clock=clock,
        floats=np.array([0.001, 0.9]),
        length_now=np.zeros(3),
        length=np.zeros(3),
        xpos=np.zeros((5, 3)),
        xquat=np.zeros((5, 4)),
        tf_body=np.array([[1, 4], [2, 3]][:n_machines], dtype=np.int64),
        tf_t=np.zeros(n_tf),
        tf_pos=np.zeros((n_tf, n_machines, 2, 3)),
        tf_quat=np.zeros((n_tf, n_machines, 2, 4)),
        hand_on=np.full((n_machines, 2), -1.0),
        ob=rng.normal(size=(3, n_obs, n_machines)),
        rows=np.array([0] * 11 + [2], dtype=np.int64),  # disp_applied_m3 is row 2
    )
    return arrays


@pytest.mark.parametrize("n_transport", [0, 3, 5, 12])
def test_the_control_callback_acts_at_its_steps_and_only_there(n_transport):
    """Step by step, as MuJoCo calls it: /tf every 20 steps from the poses of that step; the
    sample's lengths are the step before's; each command handed on n_transport steps after
    its sample (every 5 steps), held between; an active limit remembered; nothing past the
    run's end. The expected values are built here from the inputs."""
    from skidsteer.run import control_callback as cc

    n_machines, n_steps, ctl_every, tf_every = 2, 47, 5, 20
    a = _route_arrays(n_machines, n_steps, ctl_every, tf_every, n_transport, hand_on=1)
    route = cc.Route(None, a, predictive=False, cmd_col=0)
    rng = np.random.default_rng(3)
    applied = a["ob"][2]  # (n_obs, N): the command of each sample
    last_length = a["length"].copy()
    for k in range(n_steps + 3):
        now = rng.normal(size=3)
        a["length_now"][:] = now
        a["xpos"][:] = rng.normal(size=(5, 3))
        a["xquat"][:] = rng.normal(size=(5, 4))
        cc.step_events(*route.arguments(1 if k == 30 else 0))
        if k >= n_steps:  # past the end: nothing moves
            np.testing.assert_array_equal(a["length"], last_length)
            assert a["clock"][cc.C_NEXT_STEP] == n_steps
            continue
        np.testing.assert_array_equal(a["length"], now)
        last_length = now
        if k % tf_every == 0:
            i = k // tf_every
            assert a["tf_t"][i] == k * 0.001
            np.testing.assert_array_equal(a["tf_pos"][i], a["xpos"][a["tf_body"]])
            np.testing.assert_array_equal(a["tf_quat"][i], a["xquat"][a["tf_body"]])
        issued = [j for j in range(0, k + 1 - n_transport) if j % ctl_every == 0]
        want = applied[issued[-1] // ctl_every] if issued else np.full(n_machines, -1.0)
        np.testing.assert_array_equal(a["hand_on"][:, 1], want, err_msg=f"step {k}")
        np.testing.assert_array_equal(a["hand_on"][:, 0], -1.0)
        assert a["clock"][cc.C_AT_STOP] == (k >= 30), k
        assert a["clock"][cc.C_NEXT_STEP] == k + 1
    assert a["tf_t"][2] == 0.04


def test_the_control_callback_hands_nothing_on_where_the_sample_writes_the_commands():
    from skidsteer.run import control_callback as cc

    a = _route_arrays(2, 12, 5, 20, 0, hand_on=0)
    route = cc.Route(None, a, predictive=False, cmd_col=0)
    for _ in range(12):
        cc.step_events(*route.arguments(0))
    np.testing.assert_array_equal(a["hand_on"], -1.0)


def test_the_control_callback_refuses_an_array_it_would_misread():
    """The compiled callback reads each array by address as a C-contiguous block of one
    dtype and rank: anything else is refused, naming it."""
    from skidsteer.run import control_callback as cc

    a = _route_arrays(2, 12, 5, 20, 0, hand_on=0)
    a["ob"] = np.zeros((3, 4, 2))[:, ::2]
    with pytest.raises(TypeError, match="callback's ob: float64 3-d strided"):
        cc.Route(None, a, predictive=False, cmd_col=0)
    a = _route_arrays(2, 12, 5, 20, 0, hand_on=0)
    a["lift"] = np.zeros(2, dtype=np.int32)
    with pytest.raises(TypeError, match="callback's lift: int32 1-d C, expected"):
        cc.Route(None, a, predictive=False, cmd_col=0)


def test_the_sample_arguments_are_named_in_the_compiled_sample_s_order():
    """The callback takes the sample's arrays by these names: they must be its parameters."""
    import inspect

    from skidsteer.run import control_sample as cs

    names = list(inspect.signature(cs._control_sample.py_func).parameters)
    assert tuple(names[2:-1]) == cs.SAMPLE_ARGUMENTS


def test_the_compiled_callback_finds_nefc():
    """d->nefc by its address, as the compiled callback reads it, on a model whose joint
    limit is active and then not."""
    import ctypes

    import mujoco

    from skidsteer.run.control_callback import nefc_address

    xml = (
        '<mujoco><compiler angle="radian"/><worldbody><body>'
        '<joint type="hinge" range="0 0.1"/>'
        '<geom size=".1" mass="1"/></body></worldbody></mujoco>'
    )
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    for q, want in ((0.5, 1), (0.05, 0)):
        d.qpos[0] = q
        mujoco.mj_forward(m, d)
        assert d.nefc == want
        assert ctypes.c_int.from_address(nefc_address(d)).value == want


def test_a_controller_the_sample_does_not_compile_is_refused():
    """A subclass's Python plan would be silently replaced by the baseline's compiled one."""
    from hydraulics.circuit import HydraulicParams
    from observer.batched import BatchedObserver
    from skidsteer.run.control import ControlParams
    from skidsteer.run.control_sample import ControlSample
    from skidsteer.run.sensors import SensorParams

    class Mine(BaselineVelocityController):
        def plan_m3(self, *args):  # pragma: no cover - never called
            return 0.0, []

    hp = HydraulicParams()
    obs = BatchedObserver(PredictiveObserver(hp), 1)
    plant = (np.zeros(6), np.zeros((6, 1), dtype=np.intp), np.zeros(1), np.zeros(1, np.intp), 0.0)
    with pytest.raises(TypeError, match="Mine: the control sample runs the baseline"):
        ControlSample(
            Mine(hp, ControlParams()),
            obs,
            SensorArray(SensorParams(), [0], 4),
            np.zeros(4),
            0,
            np.zeros((20, 4, 1)),
            plant,
        )


def test_cached_sample_follows_an_edit_of_a_function_it_compiles(tmp_path):
    """numba caches the sample by its own code; the hash of the sources it compiles in makes
    an edit of the controller (another file) recompile it instead of running the old law."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    for name in ("hydraulics", "skidsteer", "observer", "models"):
        shutil.copytree(root / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    check = (
        "from skidsteer.run.simulation import simulate\n"
        "r = simulate('lower-fast', controller='predictive')\n"
        "print(float(r.observer['disp_applied_m3'].sum()))\n"
    )

    def run() -> str:
        env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"}
        out = subprocess.run(
            [sys.executable, "-c", check], cwd=tmp_path, env=env, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    before = run()
    assert run() == before  # loaded from the cache: the same
    control = tmp_path / "skidsteer" / "run" / "control.py"
    text = control.read_text()
    edited = text.replace("damping * vmax * dp_ac / 1e5", "damping * vmax * dp_ac / 2e5")
    assert edited != text
    control.write_text(edited)
    assert run() != before


def test_the_loop_leaves_mujoco_for_its_checks_each_second_and_each_python_sample():
    """Every check interval and every second (progress), also where one is not a multiple of
    the other (a 3 ms control period: 99 and 999 steps), every sample for a Python
    controller, and the end."""
    from skidsteer.run.simulation import stop_marks

    n = 3500
    assert list(stop_marks(n, (99, 999), 3, False)) == sorted(
        set(range(0, n, 99)) | set(range(0, n, 999)) | {n}
    )
    assert list(stop_marks(n, (100, 1000), 5, True)) == sorted(
        set(range(0, n, 100)) | set(range(0, n, 5)) | {n}
    )


def test_progress_comes_each_simulated_second_at_a_period_that_does_not_divide_it():
    import dataclasses

    from skidsteer.run.scenarios import resolve
    from skidsteer.run.simulation import simulate

    seen: list[float] = []
    sc = dataclasses.replace(resolve("hold"), duration_s=2.5)
    period = {"control.period_s": 0.003, "observer.sample_time_s": 0.003}
    simulate(sc, overrides=period, progress=seen.append)
    assert seen == [0.0, pytest.approx(0.999 / 2.5), pytest.approx(1.998 / 2.5)]


def test_an_extra_forward_pass_during_a_run_is_refused(monkeypatch):
    """MuJoCo's control callback runs in every forward pass: one more than the steps would
    shift every later sample, /tf and command by a step, so the loop refuses the run."""
    import mujoco

    from skidsteer.run.simulation import simulate

    real = mujoco.mj_step

    def step_and_forward(m, d, nstep=1):
        real(m, d, nstep=nstep)
        mujoco.mj_forward(m, d)

    monkeypatch.setattr(mujoco, "mj_step", step_and_forward)
    try:
        simulate("hold")
        message = "the run completed"
    except RuntimeError as exc:
        message = str(exc)
    assert message == "the control callback ran 101 times in 100 steps", message
