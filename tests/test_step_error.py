"""The circuit step knows its own error (hydraulics.step_error): it flags what step doubling
finds, sub-steps to the fine answer, converges at allowed extremes, and refuses what it
cannot meet."""

from __future__ import annotations

import numpy as np
import pytest

from hydraulics.circuit import (
    N_STATES,
    HydraulicParams,
    single_step_kernel,
    step_constants,
    step_kernel,
)
from skidsteer.cli import main
from skidsteer.run.guard import RunError
from skidsteer.run.scenarios import builtin
from skidsteer.run.simulation import simulate

H = 1e-3


def _scale(p: HydraulicParams) -> np.ndarray:
    """Each state's tolerance (the displacement is not held to one)."""
    tp, ty = p.step.pressure_tolerance_pa, p.step.lift_tolerance
    return np.array([np.inf, tp, tp, tp, ty, ty, tp, tp])


def _states(overrides: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each logged step of lower-fast at 0 kg: state entering it, its command, x and v (the
    run must meet its step tolerance: a refusal is a failure of the step, asserted)."""
    try:
        run = simulate(builtin("lower-fast"), payload_kg=0.0, overrides=overrides)
    except RunError as e:
        raise AssertionError(f"the run refused: {e}") from None
    s = run.extra["circuit_state"]
    cmd = np.repeat(run.observer["disp_applied_m3"], 5)[: len(s)]
    return s, cmd, run.boom["x_m"], run.boom["v_mps"]


def _doubling_error(y0, cmd, x, v, c, scale) -> float:
    """One step against two half steps (Richardson), as a fraction of the tolerance."""
    one = single_step_kernel(*y0, cmd, x, v, H, c)
    half = single_step_kernel(*y0, cmd, x - 0.25 * H * v, v, H / 2, c)
    two = single_step_kernel(*half[:N_STATES], cmd, x + 0.25 * H * v, v, H / 2, c)
    return float(np.max(np.abs(np.subtract(two[:N_STATES], one[:N_STATES])) / scale))


def test_the_estimate_flags_every_step_that_step_doubling_finds_off():
    """Over the empty bucket's limit cycle, every step whose one-step-against-two-halves
    difference exceeds the tolerance is one the step's own estimate flags (and the cycle
    has such steps: the check is not empty); on a hold, no step is flagged."""
    p = HydraulicParams()
    c, scale = step_constants(p), _scale(p)
    s, cmd, x, v = _states({})
    est, dbl = [], []
    for k in range(50, len(s) - 1):
        y0 = s[k].tolist()
        est.append(single_step_kernel(*y0, cmd[k], x[k], v[k], H, c)[N_STATES])
        dbl.append(_doubling_error(y0, cmd[k], x[k], v[k], c, scale))
    est, dbl = np.array(est), np.array(dbl)
    assert (dbl > 1.0).sum() >= 3
    missed = (dbl > 1.0) & (est <= 1.0)
    assert not missed.any(), f"{missed.sum()} steps off by {dbl[missed].max():.2f}x unflagged"
    hold = simulate(builtin("hold"), payload_kg=400.0)
    h_s = hold.extra["circuit_state"]
    worst = max(
        single_step_kernel(*h_s[k].tolist(), 0.0, hold.boom["x_m"][k], 0.0, H, c)[N_STATES]
        for k in range(0, len(h_s), 50)
    )
    assert worst < 0.1


def _fine(y0, cmd, x, v, c, n=1000) -> np.ndarray:
    """The step as n sub-steps of the plain step, the piston moving across them."""
    y = list(y0)
    k = H / n
    for i in range(n):
        y = list(single_step_kernel(*y, cmd, x + ((i + 0.5) * k - 0.5 * H) * v, v, k, c))
        y = y[:N_STATES]
    return np.array(y)


def test_a_step_that_misses_its_tolerance_is_sub_stepped_to_the_fine_answer():
    """With the pilot orifice at its largest, steps the estimate flags are taken in
    sub-steps: where it reports the tolerance met (most of them), the result lands within the
    tolerance of a thousand sub-steps, where the plain step did not."""
    name, value = "hydraulics.pocv.pilot_orifice_diameter_m", 0.01
    p = HydraulicParams().with_override(name, value)
    c, scale = step_constants(p), _scale(p)
    # the states of a run held to no tolerance (so that the run itself cannot refuse)
    loose = {"hydraulics.step.pressure_tolerance_pa": 1e7, "hydraulics.step.lift_tolerance": 10.0}
    s, cmd, x, v = _states({name: value, **loose})
    flagged = [
        k
        for k in range(50, len(s) - 1)
        if single_step_kernel(*s[k].tolist(), cmd[k], x[k], v[k], H, c)[N_STATES] > 1.0
    ]
    assert len(flagged) >= 20
    plain_off = met = 0
    picked = flagged[:: max(1, len(flagged) // 12)]
    for k in picked:
        y0 = s[k].tolist()
        out = step_kernel(*y0, cmd[k], x[k], v[k], H, c)
        if out[N_STATES] > 1.0:  # missed even in the finest sub-steps: a run would refuse
            continue
        met += 1
        fine = _fine(y0, cmd[k], x[k], v[k], c)
        got = np.abs(np.array(out[:N_STATES]) - fine) / scale
        assert got.max() <= 1.0, f"step {k}: {got.max():.2f}x the tolerance from the fine step"
        plain = single_step_kernel(*y0, cmd[k], x[k], v[k], H, c)
        plain_off += np.max(np.abs(np.array(plain[:N_STATES]) - fine) / scale) > 1.0
    # measured: 10 of 13 met it (the other three land within 0.01 of the tolerance of the fine
    # step too: the estimate is conservative there); the plain step 1.3-163 tolerances off
    assert met > len(picked) / 2, f"{met} of {len(picked)} flagged steps met the tolerance"
    assert plain_off >= 0.8 * met


# The allowed extremes that ran unconverged at the default step before it held a tolerance;
# each against the same run at an eighth of the step.
EXTREMES = [
    ("hydraulics.cylinder.line_volume_m3", 1e-5),
    ("hydraulics.pocv.seat_diameter_m", 0.005),
    ("hydraulics.pocv.seat_diameter_m", 0.002),
    ("hydraulics.pocv.pilot_orifice_diameter_m", 0.01),
    ("hydraulics.pocv.pilot_check_diameter_m", 0.02),
]
DP_AGREEMENT_PA = 5e5  # the cycle's extremes, 2.5x the step's local pressure tolerance
SWITCH_AGREEMENT = 2


@pytest.mark.parametrize(("name", "value"), EXTREMES)
def test_allowed_extremes_give_the_converged_cycle_at_the_default_step(name, value):
    """lower-fast at 0 kg: dp's extremes within 5 bar and the quadrant switches within 2
    of the run at dt / 8."""
    runs = [
        simulate(
            builtin("lower-fast"),
            payload_kg=0.0,
            overrides={name: value, "simulation.timestep_s": dt},
        )
        for dt in (1e-3, 0.125e-3)
    ]
    (lo, hi), (lo_ref, hi_ref) = [(r.boom["dp_pa"].min(), r.boom["dp_pa"].max()) for r in runs]
    assert abs(lo - lo_ref) <= DP_AGREEMENT_PA and abs(hi - hi_ref) <= DP_AGREEMENT_PA, (
        f"dp {lo / 1e5:.1f}..{hi / 1e5:.1f} bar against {lo_ref / 1e5:.1f}..{hi_ref / 1e5:.1f}"
    )
    sw = [r.quadrant_switches() for r in runs]
    assert abs(sw[0] - sw[1]) <= SWITCH_AGREEMENT, sw


def test_the_stop_span_beyond_its_range_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "x.mcap"
    code = main(
        ["run", "lower-fast", "--set", "hydraulics.pocv.stop_span_pa=2e11", "--out", str(out)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "stop_span_pa" in err and not out.exists()


def test_a_step_that_cannot_meet_its_tolerance_refuses_the_run(tmp_path, capsys):
    """A tolerance no sub-step can meet in the cycle: exit 2, one line naming the tolerance
    and the time, nothing written."""
    out = tmp_path / "x.mcap"
    code = main(
        [
            "run",
            "lower-fast",
            "--payload-kg",
            "0",
            "--set",
            "hydraulics.step.pressure_tolerance_pa=2",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "\n" not in err and "pressure_tolerance_pa=2" in err and "t = " in err
    assert not out.exists() and not list(tmp_path.iterdir())
