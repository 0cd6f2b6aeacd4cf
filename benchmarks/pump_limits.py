"""The pump's own limits, measured: the lower-fast cycle, its relief sensitivity, the hold and
the energy balance.

    python benchmarks/pump_limits.py [--json OUT.json] [--quick]

1. lower-fast at 0/45/150/200/400 kg: the III<->IV cycle's dp range, frequency, switches;
2. lower-fast at 0 kg with the relief at 210 and at 250 bar: the dp range of each;
3. holding at 45/300/700 kg, pump at zero displacement, averaged over 1-3 s: the creep
   against the leakage's own prediction (the oil line A loses, over A_p) and the holding
   pressure against MuJoCo's inverse dynamics (A_p (p_A - alpha p_B) against the force that
   holds the boom still), without and with the creeping seal's friction;
4. the energy balance of every built-in scenario at 0, 420 and 840 kg: what the shafts gave
   less everything the account names, over the larger of what the shafts gave and the work
   against gravity.
"""

from __future__ import annotations

import argparse
import json

import mujoco
import numpy as np

from hydraulics.circuit import P_A, P_B, HydraulicParams, flows
from hydraulics.fluid import density_ratio
from hydraulics.friction import friction_force
from skidsteer.machine.plant import Plant
from skidsteer.run.scenarios import names
from skidsteer.run.simulation import simulate

CYCLE_PAYLOADS = (0.0, 45.0, 150.0, 200.0, 400.0)
HOLD_PAYLOADS = (45.0, 300.0, 700.0)
ENERGY_PAYLOADS = (0.0, 420.0, 840.0)
SUPPLIED = ("pump_shaft_net_j", "charge_pump_shaft_j")


def cycle(run) -> dict:
    b = run.boom
    q, t = b["quadrant"], b["t_s"]
    idx = np.flatnonzero((q[1:] != q[:-1]) & (q[1:] >= 3) & (q[:-1] >= 3)) + 1
    out = {"switches": int(len(idx))}
    if len(idx) >= 2:
        w = slice(idx[0], idx[-1] + 1)
        out.update(
            frequency_hz=round(float((len(idx) / 2) / (t[idx[-1]] - t[idx[0]])), 2),
            dp_min_bar=round(float(b["dp_pa"][w].min()) / 1e5, 1),
            dp_max_bar=round(float(b["dp_pa"][w].max()) / 1e5, 1),
        )
    return out


def hold(payload: float) -> dict:
    """Averaged over 1-3 s (every 10th step): the boom rings about its creep, lightly damped."""
    params = HydraulicParams()
    a_p, alpha = params.cylinder.piston_area_m2, params.cylinder.area_ratio
    rows = []
    with Plant(payload, params, phi0_rad=0.3) as plant:
        machine = plant.machine
        m, d = plant.model, plant.data
        for i in range(3000):
            plant.step(0.0)
            if i < 1000 or i % 10:
                continue
            s = np.array(plant.state)
            v = machine.cylinder_velocity_mps()
            q = flows(s, params)
            lost = q.internal_leak_a_to_b + q.case_drain_a
            lost = lost + q.pilot_a_to_l - q.pocv_l_to_a
            phi = machine.boom_angle_rad()
            held = mujoco.MjData(m)
            held.qpos[:] = d.qpos
            mujoco.mj_inverse(m, held)
            torque = held.qfrc_inverse[machine.boom_dof_adr]
            h = 1e-5
            arm = (machine.cylinder_length_at(phi + h) - machine.cylinder_length_at(phi - h)) / (
                2 * h
            )
            static = torque / arm
            friction = float(friction_force(v, s[P_A], s[P_B], params.friction))
            r_a = float(density_ratio(s[P_A], params.fluid))
            force = a_p * (s[P_A] - alpha * s[P_B])
            rows.append((-v, float(lost) / r_a / a_p, s[P_A], force, static, friction))
    creep, predicted, p_a, force, static, friction = np.mean(rows, axis=0)
    return {
        "creep_mm_s": round(creep * 1e3, 4),
        "predicted_creep_mm_s": round(predicted * 1e3, 4),
        "p_a_bar": round(p_a / 1e5, 2),
        "holding_error_pct": round(100 * (force - static) / static, 3),
        "with_friction_error_pct": round(100 * (force - static - friction) / static, 3),
        "seal_friction_n": round(friction, 1),
    }


def energy(scenario: str, payload: float) -> dict:
    e = simulate(scenario, payload_kg=payload).summary()["energy_j"]
    supplied = sum(e[k] for k in SUPPLIED)
    scale = max(abs(supplied), abs(e["work_against_gravity_j"]))
    if "work_on_piston_j" in e:  # the circuit's own account
        from skidsteer.run.energy import energy_residual, mechanical_residual

        residual, mech = energy_residual(e), mechanical_residual(e)
    else:  # the older account: losses, friction and gravity
        named = sum(v for k, v in e.items() if k.startswith("loss_"))
        residual, mech = supplied - named - e["work_against_gravity_j"], float("nan")
    return {
        "supplied_j": round(supplied, 1),
        "gravity_j": round(e["work_against_gravity_j"], 1),
        "residual_j": round(residual, 1),
        "residual_pct": round(100 * residual / scale, 3),
        "mechanical_residual_j": round(mech, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--skip-energy", action="store_true")
    args = ap.parse_args()
    report: dict = {"cycle": {}, "relief": {}, "hold": {}, "energy": {}}
    for kg in CYCLE_PAYLOADS:
        report["cycle"][f"{kg:g}"] = c = cycle(simulate("lower-fast", payload_kg=kg))
        print(f"cycle {kg:4.0f} kg: {json.dumps(c)}", flush=True)
    for bar in (210, 250):
        run = simulate(
            "lower-fast", payload_kg=0.0, overrides={"hydraulics.relief.setting_pa": bar * 1e5}
        )
        report["relief"][str(bar)] = c = cycle(run)
        print(f"relief {bar} bar: {json.dumps(c)}", flush=True)
    for kg in HOLD_PAYLOADS:
        report["hold"][f"{kg:g}"] = h = hold(kg)
        print(f"hold {kg:4.0f} kg: {json.dumps(h)}", flush=True)
    if not args.skip_energy:
        for sc in names():
            for kg in ENERGY_PAYLOADS:
                report["energy"][f"{sc} {kg:g}"] = e = energy(sc, kg)
                print(f"energy {sc:12s} {kg:4.0f} kg: {json.dumps(e)}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
