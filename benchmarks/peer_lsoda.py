"""A peer for the speed figures: the same circuit integrated by scipy's LSODA.

    python benchmarks/peer_lsoda.py [--duration-s 3.0]

The circuit is this project's own right-hand side (:func:`hydraulics.circuit.derivatives`,
numpy, the components' functions: the same oil balances, valves and pump), and the boom a
single degree of freedom at the piston, m_eq(x) x'' = F_cyl - F_L(x), its equivalent mass
and gravity load read off a lower-fast run at 0 kg as functions of the piston's position (the
frame on its tyres left out), driven by that run's displacement command. LSODA (stiff/non-stiff
switching, rtol 1e-6) integrates it from the run's first state; the figure is its wall time per
simulated second against the run's own (``simulate``, MuJoCo and the compiled circuit).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from hydraulics.circuit import N_STATES, HydraulicParams, cylinder_force, derivatives
from skidsteer.run.simulation import simulate

SCENARIO = "lower-fast"
# Absolute tolerances: x [m], v [m/s], then the circuit's states (V, p_A, p_B, p_L [Pa], the
# pistons [lifts], the reliefs' openings [Pa]).
ATOL = np.array([1e-8, 1e-6, 1e-10, 10.0, 10.0, 10.0, 1e-6, 1e-6, 10.0, 10.0])


def model(duration_s: float):
    """(right-hand side, initial state, the run it was read off)."""
    run = simulate(SCENARIO, payload_kg=0.0)
    b = run.boom
    p = HydraulicParams()
    order = np.argsort(b["x_m"])
    xs = b["x_m"][order]
    m_eq, f_l = b["m_eq_kg"][order], b["load_force_n"][order]
    t_cmd, cmd = b["t_s"], b["disp_cmd_m3"]

    def rhs(t, y):
        x, v, s = y[0], y[1], y[2:]
        force = float(cylinder_force(s, v, p))
        acc = (force - np.interp(x, xs, f_l)) / np.interp(x, xs, m_eq)
        ds = derivatives(s, np.interp(t, t_cmd, cmd), x, v, p)
        return np.concatenate([[v, acc], ds])

    y0 = np.concatenate([[b["x_m"][0], 0.0], run.extra["circuit_state"][0]])
    assert y0.size == 2 + N_STATES
    return rhs, y0, run


def lsoda_s_per_simulated_s(duration_s: float) -> tuple[float, float, int, bool]:
    """(LSODA's wall per simulated second, the run's, right-hand side calls, success)."""
    rhs, y0, run = model(duration_s)
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, duration_s), y0, method="LSODA", rtol=1e-6, atol=ATOL)
    wall = time.perf_counter() - t0
    return wall / duration_s, run.wall_s / run.scenario.duration_s, sol.nfev, bool(sol.success)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=3.0)
    args = ap.parse_args()
    peer, ours, nfev, ok = lsoda_s_per_simulated_s(args.duration_s)
    print(f"LSODA: {peer:.2f} s per simulated second ({nfev} right-hand sides, success {ok})")
    print(f"simulate(): {ours:.4f} s per simulated second: {peer / ours:.0f} x faster")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
