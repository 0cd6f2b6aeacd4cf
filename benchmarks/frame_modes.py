"""The frame's modes on its tyres with the boom held still, per payload.

    python benchmarks/frame_modes.py [payload_kg ...]

At the rest pose where the operator scenarios start (lower-step's start fraction), the
frame's surge, heave and pitch DOFs: their mass matrix M (MuJoCo's, the boom and bucket
moving rigidly with the frame) and their stiffness K (the tyres' and surge springs', by
differences of the generalised forces about the settled rest), the modes of M^-1 K. The
lowest, mostly pitch, is what a step in the boom's acceleration excites (its period sets
``predictive.pitch_shaper_s`` = T_p / 2); the oil spring of the cylinders, stiffer, lowers it
a little in a run.
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np

from skidsteer.machine.multibody import Machine
from skidsteer.run.scenarios import builtin

END_MARGIN_RAD = 0.02  # the run's start clear of the stops (skidsteer.run.simulation)


def frame_modes_hz(payload_kg: float, start_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The frame's natural frequencies [Hz] (ascending) and mode shapes (surge, heave,
    pitch per column) at rest with the boom held at ``start_fraction`` of its range."""
    mc = Machine(payload_kg)
    m, d = mc.model, mc.data
    lo, hi = mc.lift_range_rad()
    mc.pose(lo + END_MARGIN_RAD + start_fraction * (hi - lo - 2 * END_MARGIN_RAD))
    dofs, qpos = mc.frame_dof_adr, mc.frame_qpos_adr
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    mass = full[np.ix_(dofs, dofs)]

    def force() -> np.ndarray:
        mujoco.mj_forward(m, d)
        return (d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias)[dofs].copy()

    f0, step = force(), 1e-7
    stiffness = np.empty((len(dofs), len(dofs)))
    for j, q in enumerate(qpos):
        d.qpos[q] += step
        stiffness[:, j] = -(force() - f0) / step
        d.qpos[q] -= step
    w2, shapes = np.linalg.eig(np.linalg.solve(mass, stiffness))
    order = np.argsort(w2.real)
    return np.sqrt(np.abs(w2.real[order])) / (2.0 * np.pi), shapes[:, order].real


def main(argv: list[str]) -> None:
    payloads = [float(a) for a in argv] or [0.0, 160.0, 400.0, 840.0]
    start = builtin("lower-step").start_fraction
    head = f"{'payload [kg]':>12} {'modes [Hz]':>24} {'T_p / 2 [s]':>12}"
    print(head + "  lowest mode (surge, heave, pitch)")
    for p in payloads:
        f, shapes = frame_modes_hz(p, start)
        shape = shapes[:, 0] / np.abs(shapes[:, 0]).max()
        print(
            f"{p:12.0f} {' '.join(f'{x:7.3f}' for x in f):>24} {0.5 / f[0]:12.3f}  "
            f"{np.array2string(shape, precision=2)}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
