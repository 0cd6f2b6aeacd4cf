"""Timestep convergence of the coupled truth: dp over a lift-and-lower cycle against dt/8.

    python benchmarks/convergence.py

Prints the max and RMS difference of dp = p_A - p_B at each timestep against the dt = 0.125 ms
reference (the same cycle as tests/test_hydraulics.py::test_timestep_convergence_...).
"""

from __future__ import annotations

import numpy as np

from skidsteer.run.scenarios import Scenario, builtin
from skidsteer.run.simulation import simulate


def cycle() -> Scenario:
    return builtin("lift-lower")


def main() -> None:
    ref = simulate(cycle(), overrides={"simulation.timestep_s": 0.125e-3})
    print(f"{'dt [ms]':>8} {'max |ddp| [bar]':>16} {'RMS [bar]':>10} {'real-time factor':>17}")
    for dt in (2.5e-3, 1e-3, 0.5e-3, 0.25e-3):
        run = simulate(cycle(), overrides={"simulation.timestep_s": dt})
        dp = np.interp(ref.boom["t_s"], run.boom["t_s"], run.boom["dp_pa"])
        err = dp - ref.boom["dp_pa"]
        rtf = run.summary()["real_time_factor"]
        print(
            f"{dt * 1e3:8.3f} {np.abs(err).max() / 1e5:16.3f} "
            f"{np.sqrt(np.mean(err**2)) / 1e5:10.3f} {rtf:17.2f}"
        )


if __name__ == "__main__":
    main()
