"""The circuit's physics, audited: oil balance, charge pressure, check valves, limit cycle.

    python benchmarks/circuit_audit.py [--json OUT.json]

Every figure a fluid-power engineer would check first, from the circuit states logged at each
plant step (``run.extra["circuit_state"]``), at default parameters:

1. the oil balance of every built-in scenario at 0, 420 and 840 kg (change in oil held less
   what crossed the boundary, against the oil the pump moved), and with the charge pump halved;
2. the lowest low-side and charge pressures, and the time a line spends below 0.5 bar absolute;
3. the check valves in lower-fast at 0 kg: the volume each passes while its own static balance
   says closed, per opening against the volume while it says open, and the time both are open;
4. the III<->IV limit cycle in lower-fast at 0 kg at dt, dt/2 and dt/4;
5. the oscillation against payload (lower-fast, 0/45/150/200/400/840 kg).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from hydraulics.circuit import P_A, P_B, P_L, S_A, S_B, HydraulicParams, flows
from hydraulics.fluid import ATMOSPHERE_PA
from hydraulics.valves import check_lift, check_valve_static_opening, open_fraction, poppet_lift
from skidsteer.run.energy import oil_balance
from skidsteer.run.scenarios import names
from skidsteer.run.simulation import simulate

PAYLOADS = (0.0, 420.0, 840.0)
OSC_PAYLOADS = (0.0, 45.0, 150.0, 200.0, 400.0, 840.0)


def balance(scenario: str, payload: float, overrides: dict | None = None) -> dict:
    run = simulate(scenario, payload_kg=payload, overrides=overrides or {})
    params = run.params.hydraulics
    ob = oil_balance(run.boom["t_s"], run.extra["circuit_state"], run.boom["x_m"], params)
    b = run.boom
    low = np.minimum(b["p_a_pa"], b["p_b_pa"])
    dt = run.params.simulation.timestep_s
    return {
        "scenario": scenario,
        "payload_kg": payload,
        "error_ml": ob["error_m3"] * 1e6,
        "moved_ml": ob["moved_m3"] * 1e6,
        "error_per_moved": ob["error_m3"] / max(ob["moved_m3"], 1e-12),
        "low_side_min_bar": float(low.min()) / 1e5,
        "charge_min_bar": float(b["p_charge_pa"].min()) / 1e5,
        "near_vacuum_s": float(np.sum(low + ATMOSPHERE_PA < 0.5e5) * dt),
    }


def valves(run) -> dict:
    p = run.params.hydraulics
    cv = p.pocv
    s = run.extra["circuit_state"]
    dt = run.params.simulation.timestep_s
    q = flows(s, p)
    out: dict = {}
    openings = {}
    for name, piston, line, pilot, flow in [
        ("a", S_A, P_A, P_B, q.pocv_l_to_a),
        ("b", S_B, P_B, P_A, q.pocv_l_to_b),
    ]:
        _, static = check_valve_static_opening(s[:, line], s[:, pilot], s[:, P_L], cv)
        lift = poppet_lift(s[:, piston], check_lift(s[:, line], s[:, P_L], cv), cv)
        actual = open_fraction(lift)
        openings[name] = actual
        on = np.concatenate([[False], actual > 0.01, [False]])
        edges = np.flatnonzero(np.diff(on.astype(int)))
        ratios, closed_total = [], 0.0
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            vol = np.abs(flow[a:b]) * dt
            closed = static[a:b] < 0.01
            fwd, rev = float(vol[~closed].sum()), float(vol[closed].sum())
            closed_total += rev
            if fwd > 1e-6:
                ratios.append(rev / fwd)
        out[f"{name}_closed_balance_ml"] = closed_total * 1e6
        out[f"{name}_closing_per_opening_median"] = float(np.median(ratios)) if ratios else None
        out[f"{name}_closing_per_opening_max"] = float(np.max(ratios)) if ratios else None
    both = (openings["a"] > 0.1) & (openings["b"] > 0.1)
    out["both_open_s"] = float(both.sum() * dt)
    if both.any():
        spread = np.maximum(
            np.abs(s[both, P_A] - s[both, P_L]), np.abs(s[both, P_B] - s[both, P_L])
        )
        out["both_open_within_5_bar_of_charge"] = float(np.mean(spread < 5e5))
    return out


def cycle(run) -> dict:
    b = run.boom
    q, t = b["quadrant"], b["t_s"]
    idx = np.flatnonzero((q[1:] != q[:-1]) & (q[1:] >= 3) & (q[:-1] >= 3)) + 1
    out = {"switches": int(len(idx)), "dp_min_bar": float(b["dp_pa"].min()) / 1e5}
    if len(idx) >= 2:
        w = slice(idx[0], idx[-1] + 1)
        out.update(
            frequency_hz=float((len(idx) / 2) / (t[idx[-1]] - t[idx[0]])),
            cycle_dp_min_bar=float(b["dp_pa"][w].min()) / 1e5,
            cycle_dp_max_bar=float(b["dp_pa"][w].max()) / 1e5,
            cycle_v_min_mps=float(b["v_mps"][w].min()),
            cycle_v_max_mps=float(b["v_mps"][w].max()),
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args()
    report: dict = {"balance": [], "cycle_by_dt": {}, "oscillation": {}}
    print("1-2. oil balance and pressures (error: positive = oil created)")
    todo = [(sc, kg) for sc in names() for kg in PAYLOADS]
    for i, (sc, kg) in enumerate(todo, 1):
        row = balance(sc, kg)
        report["balance"].append(row)
        print(
            f"  [{i:2d}/{len(todo)}] {sc:12s} {kg:4.0f} kg  error {row['error_ml']:+8.3f} mL of "
            f"{row['moved_ml']:6.0f} mL ({row['error_per_moved']:+.1e})  low side >= "
            f"{row['low_side_min_bar']:6.2f} bar  p_L >= {row['charge_min_bar']:5.2f} bar  "
            f"below 0.5 bar abs {row['near_vacuum_s']:.3f} s"
        )
    halved = HydraulicParams().charge.pump_displacement_m3 / 2
    row = balance("raise-lower", 0.0, {"hydraulics.charge.pump_displacement_m3": halved})
    report["forced_cavitation"] = row
    print(
        f"  charge pump halved, raise-lower 0 kg: error {row['error_ml']:+.3f} mL of "
        f"{row['moved_ml']:.0f} mL ({row['error_per_moved']:+.1e}), low side >= "
        f"{row['low_side_min_bar']:.2f} bar, below 0.5 bar abs {row['near_vacuum_s']:.3f} s"
    )
    base = simulate("lower-fast", payload_kg=0.0)
    report["valves"] = valves(base)
    print("3. check valves, lower-fast 0 kg:", json.dumps(report["valves"], indent=None))
    dt = base.params.simulation.timestep_s
    print("4. limit cycle, lower-fast 0 kg")
    for factor in (1, 2, 4):
        run = (
            base
            if factor == 1
            else simulate(
                "lower-fast", payload_kg=0.0, overrides={"simulation.timestep_s": dt / factor}
            )
        )
        report["cycle_by_dt"][f"dt/{factor}"] = c = cycle(run)
        print(f"  dt/{factor}: {json.dumps(c)}")
    print("5. oscillation against payload, lower-fast")
    for kg in OSC_PAYLOADS:
        report["oscillation"][f"{kg:g}"] = c = cycle(simulate("lower-fast", payload_kg=kg))
        print(f"  {kg:4.0f} kg: {json.dumps(c)}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
