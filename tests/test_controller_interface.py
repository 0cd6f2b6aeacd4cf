"""The controller interface (skidsteer/run/controller.py): a controller of one's own runs in
simulate and simulate_batch with the same bits, the built-ins through it give their own
bits, and what a controller does wrong is one line naming it."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from skidsteer.run import scenarios
from skidsteer.run.batch import simulate_batch
from skidsteer.run.control_sample import IO_COLUMNS
from skidsteer.run.controller import (
    BaselineController,
    CompiledController,
    Controller,
    ControllerError,
    PredictiveController,
    resolve,
)
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import simulate

REALISTIC = sensor_overrides("realistic")
LF = scenarios.resolve("lower-fast", ramp_s=0.3)  # a quicker ramp: it oscillates by 1 s


def same_run(a, b) -> list[str]:
    """The signals in which two runs differ (none: the same bits)."""
    bad = [k for k in a.boom if not np.array_equal(a.boom[k], b.boom[k])]
    return bad + [k for k in a.observer if not np.array_equal(a.observer[k], b.observer[k])]


class Constant(Controller):
    """V_d = a fixed fraction of V_max, lowering."""

    name = "constant"

    def __init__(self, fraction: float = -0.4) -> None:
        self.fraction = fraction

    def start(self, setup):
        self.vmax = setup.displacement_max_m3

    def command_m3(self, s):
        return self.fraction * self.vmax


class PI(Controller):
    """Feed-forward of the joystick, and a PI that keeps the measured dp above 10 bar while
    lowering (normalised, then scaled by V_max: an environment's action gives these bits)."""

    name = "pi"
    kp_per_pa = 0.02 / 1e5  # of V_max per Pa
    ki_per_pa_s = 0.5 / 1e5

    def start(self, setup):
        self.vmax = setup.displacement_max_m3
        self.T = setup.period_s
        self.integral = np.zeros(setup.n_machines)

    def command_m3(self, s):
        ff = s.feedforward_m3 / self.vmax
        e = 10e5 - s.dp_meas_pa
        lowering = ff < 0.0
        self.integral = np.where(
            lowering, np.clip(self.integral + self.ki_per_pa_s * self.T * e, 0.0, 1.0), 0.0
        )
        u = np.where(lowering, np.minimum(ff + self.kp_per_pa * e + self.integral, 0.0), ff)
        return np.clip(u, -1.0, 1.0) * self.vmax


@pytest.mark.parametrize(
    "name, obj", [("baseline", BaselineController), ("predictive", PredictiveController)]
)
def test_the_built_ins_through_the_interface_give_their_bits(name, obj):
    a = simulate(LF, 0.0, REALISTIC, seed=5, controller=name)
    b = simulate(LF, 0.0, REALISTIC, seed=5, controller=obj())
    assert same_run(a, b) == []
    assert b.extra["controller"] == name


@pytest.mark.parametrize("make", [Constant, PI], ids=["constant", "pi"])
def test_a_controller_of_ones_own_is_the_same_in_simulate_and_simulate_batch(make):
    payloads, seeds = [0.0, 160.0], [1, 2]
    singles = [
        simulate(LF, p, REALISTIC, seed=s, controller=make()) for p, s in zip(payloads, seeds)
    ]
    batch = simulate_batch(LF, payloads, REALISTIC, seeds, controller=make(), threads=1)
    for one, many in zip(singles, batch):
        assert same_run(one, many) == []
    # the commands are the controller's: the constant holds, the PI lowers
    applied = singles[0].observer["disp_applied_m3"]
    if make is Constant:
        assert np.all(applied == -0.4 * singles[0].params.hydraulics.pump.displacement_max_m3)
    else:
        assert applied.min() < 0.0


def _pi_kernel(io, state, c, out):
    """The PI above on floats, compiled: the same operations per machine."""
    ff_col, pa_col, pb_col = c[0], c[1], c[2]
    vmax, T, kp, ki = c[3], c[4], c[5], c[6]
    for m in range(io.shape[0]):
        ff = io[m, int(ff_col)] / vmax
        e = 10e5 - (io[m, int(pa_col)] - io[m, int(pb_col)])
        if ff < 0.0:
            state[m, 0] = min(max(state[m, 0] + ki * T * e, 0.0), 1.0)
            u = min(ff + kp * e + state[m, 0], 0.0)
        else:
            state[m, 0] = 0.0
            u = ff
        out[m] = min(max(u, -1.0), 1.0) * vmax


def test_a_numba_controller_gives_the_python_controllers_bits():
    rp = simulate("hold", 0.0).params  # the nominal numbers the kernel needs
    c = (
        IO_COLUMNS.index("feedforward_m3"),
        IO_COLUMNS.index("p_a_meas_pa"),
        IO_COLUMNS.index("p_b_meas_pa"),
        rp.hydraulics.pump.displacement_max_m3,
        rp.control.period_s,
        PI.kp_per_pa,
        PI.ki_per_pa_s,
    )
    compiled = CompiledController(njit(_pi_kernel), 1, c, name="pi-numba")
    a = simulate(LF, 0.0, REALISTIC, seed=3, controller=PI())
    b = simulate(LF, 0.0, REALISTIC, seed=3, controller=compiled)
    assert same_run(a, b) == []


def test_the_object_passed_is_copied_for_the_run():
    pi = PI()
    simulate("hold", 0.0, controller=pi)
    assert not hasattr(pi, "integral")  # the run's copy was started, not this one


class ReturnsNan(Controller):
    def command_m3(self, s):
        return np.nan if s.t_s >= 0.05 else 0.0


class Raises(Controller):
    name = "raises"

    def command_m3(self, s):
        raise KeyError("gain")


def test_what_a_controller_does_wrong_is_one_line_naming_it():
    with pytest.raises(ControllerError, match=r"'custom' at t=0\.050 s returned nan"):
        simulate("hold", 0.0, controller=ReturnsNan())
    with pytest.raises(
        ControllerError, match=r"'raises' at t=0\.000 s: command_m3 raised KeyError"
    ):
        simulate("hold", 0.0, controller=Raises())
    with pytest.raises(ControllerError, match="No module named 'nosuch'"):
        resolve("nosuch:Thing")
    with pytest.raises(ControllerError, match="has no 'Nope'"):
        resolve("skidsteer.run.controller:Nope")
    with pytest.raises(ValueError, match="module:Name"):
        simulate("hold", 0.0, controller="no-colon")


def test_a_command_beyond_the_pump_is_limited_to_v_max():
    run = simulate("hold", 0.0, controller=Constant(-3.0))
    vmax = run.params.hydraulics.pump.displacement_max_m3
    assert np.all(run.observer["disp_applied_m3"] == -vmax)


def test_the_command_line_takes_module_name(tmp_path, monkeypatch, capsys):
    from skidsteer.cli import main

    (tmp_path / "my_ctl.py").write_text(
        "import numpy as np\n"
        "class Half:\n"
        "    name = 'half'\n"
        "    def command_m3(self, s):\n"
        "        return 0.5 * s.feedforward_m3\n"
        "class Bad:\n"
        "    def command_m3(self, s):\n"
        "        return np.inf\n"
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["run", "lower-fast", "--controller", "my_ctl:Half", "--out", "a.mcap"]) == 0
    for bad in ("my_ctl:Bad", "nosuch:Thing"):
        capsys.readouterr()
        assert main(["run", "lower-fast", "--controller", bad, "--out", "b.mcap"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not (tmp_path / "b.mcap").exists()


def test_fleets_on_threads_each_run_their_own_copy():
    """Eight machines on two threads: each fleet starts its own copy of the PI, so each run
    is still the single run (the first and the last compared)."""
    payloads, seeds = [0.0, 80.0, 160.0, 240.0] * 2, list(range(8))
    runs = simulate_batch(LF, payloads, REALISTIC, seeds, controller=PI(), threads=2)
    for i in (0, 7):
        single = simulate(LF, payloads[i], REALISTIC, seed=seeds[i], controller=PI())
        assert same_run(runs[i], single) == []
