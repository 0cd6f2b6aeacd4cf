"""The lower-fast limit cycle and the machine on its tyres, per payload.

    python benchmarks/frame_cycle.py [payload_kg ...]

For each payload (default 0 45 150 200 400 kg): the cycle's dp range, its frequency (dp's
sign changes while lowering at full command), the III/IV switch count, the boom assembly's
vertical reaction on the frame (m_sub (g + z''), from its centre of mass rebuilt by MuJoCo's
kinematics at every logged step), and, where the model has tyres, the smallest wheel load and
the longest time any tyre spends off the ground. Runs on a welded-frame model too (the tyre
columns are then absent and the reaction's centre of mass uses the boom angle alone).
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np

from skidsteer.machine.multibody import load_model
from skidsteer.run.simulation import simulate

TYRE_SIGNALS = ("tyre_fl_force_n", "tyre_fr_force_n", "tyre_rl_force_n", "tyre_rr_force_n")


def boom_reaction_n(payload_kg: float, boom: dict[str, np.ndarray], dt: float) -> np.ndarray:
    """Vertical force of the frame on the boom assembly, m_sub (g + z_com''), per step."""
    m = load_model(payload_kg)
    d = mujoco.MjData(m)
    boom_body = m.body("boom").id
    qb = m.joint("boom_pivot").qposadr[0]
    has_frame = "frame_heave_m" in boom
    qh = m.joint("frame_heave").qposadr[0] if has_frame else None
    qp = m.joint("frame_pitch").qposadr[0] if has_frame else None
    z = np.empty(boom["phi_rad"].size)
    for k in range(z.size):
        d.qpos[:] = 0.0
        d.qpos[qb] = boom["phi_rad"][k]
        if has_frame:
            d.qpos[qh] = boom["frame_heave_m"][k]
            d.qpos[qp] = boom["frame_pitch_rad"][k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        z[k] = d.subtree_com[boom_body, 2]
    acc = np.gradient(np.gradient(z, dt), dt)
    return m.body_subtreemass[boom_body] * (acc - m.opt.gravity[2])


def longest_run_s(mask: np.ndarray, dt: float) -> float:
    best = cur = 0
    for flag in mask.tolist():
        cur = cur + 1 if flag else 0
        best = max(best, cur)
    return best * dt


def main(payloads: list[float]) -> None:
    print(
        f"{'kg':>5} {'dp min':>7} {'dp max':>7} {'f [Hz]':>7} {'sw':>4} {'R min kN':>9} "
        f"{'R max kN':>9} {'wheel min kN':>12} {'lift-off max s':>14} {'lifted total s':>14}"
    )
    for p in payloads:
        run = simulate("lower-fast", payload_kg=p)
        b = run.boom
        dt = float(run.params.simulation.timestep_s)
        full = b["operator_cmd"] <= -0.999  # lowering at full command
        dp = b["dp_pa"][full]
        crossings = np.flatnonzero(np.diff(np.sign(dp)) != 0)
        f_hz = (
            (len(crossings) - 1) / 2.0 / ((crossings[-1] - crossings[0]) * dt)
            if len(crossings) > 2
            else float("nan")
        )
        r = boom_reaction_n(p, b, dt)
        line = (
            f"{p:5.0f} {b['dp_pa'].min() / 1e5:7.1f} {b['dp_pa'].max() / 1e5:7.1f} {f_hz:7.2f} "
            f"{run.quadrant_switches():4d} {r[2:-2].min() / 1e3:9.2f} {r[2:-2].max() / 1e3:9.2f}"
        )
        if TYRE_SIGNALS[0] in b:
            loads = np.stack([b[s] for s in TYRE_SIGNALS])
            lifted = loads <= 0.0
            line += (
                f" {loads.min() / 1e3:12.3f} "
                f"{max(longest_run_s(row, dt) for row in lifted):14.3f} "
                f"{lifted.sum(axis=1).max() * dt:14.3f}"
            )
        print(line, flush=True)


if __name__ == "__main__":
    main([float(a) for a in sys.argv[1:]] or [0.0, 45.0, 150.0, 200.0, 400.0])
