"""The circuit step's closed-form Jacobian against differences of the flows it linearises.

The oracle is the flows themselves (:func:`hydraulics.circuit.flow_jacobian_fd_kernel`'s
values, the network the step has always evaluated): every entry of the closed form must match
a central, forward or backward difference of them (a one-sided one where a branch of the flows
lies within the stencil: the upstream density's switch at zero flow, the free-flow check's at
zero pilot pressure difference), to a tolerance estimated from the differences themselves.
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hydraulics.charge import charge_relief_flow
from hydraulics.circuit import (
    HydraulicParams,
    flow_jacobian_fd_kernel,
    flow_jacobian_kernel,
    step_constants,
    step_kernel,
    step_kernel_fd,
)
from hydraulics.fluid import density_ratio, density_ratio_slope

PARAMS = HydraulicParams()
C = step_constants(PARAMS)
EPS = float(np.finfo(float).eps)
# Difference steps per state, in each state's unit: far below the flows' finest rounding
# (the pistons' stops round over some 1e-5 lifts, the laminar and contact roundings 2e4 Pa).
STEP = (1e-10, 1.0, 1.0, 1.0, 1e-9, 1e-9, 1.0, 1.0)
# The largest term of each row of the flows (oil into A, B, L [m^3/s]; the pistons' rates
# [1/s]; the reliefs' [Pa/s]): rounding in a difference is at most a few eps of it over the step.
ROW_MAGNITUDE = (1e-2, 1e-2, 1e-2, 1e4, 1e4, 1e10, 1e10)

states = st.tuples(
    st.floats(-28e-6, 28e-6),
    st.floats(-0.9e5, 250e5),
    st.floats(-0.9e5, 250e5),
    st.floats(0.0, 30e5),
    st.one_of(st.floats(-0.12, 1.02), st.floats(-0.1001, -0.0999), st.floats(0.9999, 1.0001)),
    st.one_of(st.floats(-0.12, 1.02), st.floats(-1e-4, 1e-4), st.floats(0.9999, 1.0001)),
    st.floats(0.0, 30e5),
    st.floats(0.0, 30e5),
)


def _densities(s):
    out = []
    for p in s[1:4]:
        out += [float(density_ratio(p, PARAMS.fluid)), float(density_ratio_slope(p, PARAMS.fluid))]
    return out


def _flows(s):
    return np.array(flow_jacobian_fd_kernel(*s, *_densities(s), C)[0])


def _difference(s, j, h, kind):
    up, down = list(s), list(s)
    up[j] += h
    down[j] -= h
    if kind == "central":
        return (_flows(up) - _flows(down)) / (2.0 * h)
    if kind == "forward":
        return (_flows(up) - _flows(s)) / h
    return (_flows(s) - _flows(down)) / h


def _misfit(value, reference, coarse, h, row_scale):
    """|value - reference| over a tolerance: the two steps' disagreement (the difference's
    own error, rounding and truncation), a relative 1e-6 and rounding of the row's terms."""
    tol = 8.0 * np.abs(coarse - reference) + 1e-6 * np.abs(reference) + 256.0 * EPS * row_scale / h
    return np.abs(value - reference) / tol


@settings(max_examples=300, deadline=None)
@given(states)
def test_closed_form_jacobian_matches_differences_of_the_flows(s):
    g, jac, *_ = flow_jacobian_kernel(*s, *_densities(s), C)
    # the closed form's values are the network's, bit for bit (valve_body_slope's values are
    # valve_body's)
    assert g == tuple(_flows(s))
    jac = np.array(jac)
    row_scale = np.maximum(np.abs(np.array(g)), ROW_MAGNITUDE)
    for j, h in enumerate(STEP):
        misfit = np.full(7, np.inf)
        for kind in ("central", "forward", "backward"):
            fine = _difference(s, j, 0.5 * h, kind)
            coarse = _difference(s, j, h, kind)
            misfit = np.minimum(misfit, _misfit(jac[:, j], fine, coarse, 0.5 * h, row_scale))
        worst = int(np.argmax(misfit))
        assert misfit[worst] <= 1.0, (
            f"d(flow {worst})/d(state {j}): closed form {jac[worst, j]:.6e}, "
            f"differences disagree by {misfit[worst]:.2f} x the tolerance at {s}"
        )


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.9e5, 250e5), st.floats(0.0, 30e5))
def test_case_drain_and_charge_relief_slopes(p, pl):
    s = (0.0, p, p, pl, 0.5, 0.5, 0.0, 0.0)
    _, _, case_a, case_b, relief = flow_jacobian_kernel(*s, *_densities(s), C)
    k = PARAMS.pump.case_drain_m3_s_pa
    fl = PARAMS.fluid

    def case(x):
        return k * x * float(density_ratio(x, fl))

    def charge(x):
        return float(density_ratio(x, fl)) * float(charge_relief_flow(x, PARAMS.charge))

    for value, fn, x in ((case_a, case, p), (case_b, case, p), (relief, charge, pl)):
        fine = (fn(x + 0.5) - fn(x - 0.5)) / 1.0
        coarse = (fn(x + 1.0) - fn(x - 1.0)) / 2.0
        assert _misfit(value, fine, coarse, 0.5, 1e-2) <= 1.0, (value, fine, x)


def test_softplus_slope_is_the_logistic_of_one_exponential():
    from hydraulics.circuit import _scalar_logistic, _scalar_softplus, _scalar_softplus_slope

    for t in (-50.0, -39.9, -3.0, -1e-9, 0.0, 1e-9, 2.5, 39.9, 41.0):
        value, slope = _scalar_softplus_slope(t)
        assert value == _scalar_softplus(t)  # the same bits as the step's softplus
        assert math.isclose(slope, 1.0 / (1.0 + math.exp(-t)), rel_tol=1e-15)
        assert math.isclose(slope, _scalar_logistic(t), rel_tol=1e-14, abs_tol=1e-15)


def test_closed_form_step_is_the_forward_difference_step_to_its_error():
    """The two linearisations take the same step but for the forward difference's own
    error (its 1 Pa steps against roundings of 2e4 Pa: up to some 1e-4 bar a step): over
    operating states (pistons off their stops) within 1e-3 of each state's scale (1 mbar)."""
    rng = np.random.default_rng(4)
    scale = np.array([28e-6, 1e5, 1e5, 1e5, 1.0, 1.0, 1e5, 1e5])
    worst = 0.0
    for _ in range(300):
        s = (
            rng.uniform(-28e-6, 28e-6),
            rng.uniform(5e5, 200e5),
            rng.uniform(5e5, 200e5),
            rng.uniform(15e5, 25e5),
            rng.uniform(0.05, 0.95),
            rng.uniform(0.05, 0.95),
            0.0,
            0.0,
        )
        args = (*s, rng.uniform(-28e-6, 28e-6), rng.uniform(0.0, 0.63), rng.uniform(-0.3, 0.3))
        new = np.array(step_kernel(*args, 1e-3, C)[:8])  # the eight next states
        old = np.array(step_kernel_fd(*args, 1e-3, C)[:8])
        worst = max(worst, float(np.max(np.abs(new - old) / scale)))
    assert worst < 1e-3, worst
