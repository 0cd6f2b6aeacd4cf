"""What a controller of one's own costs per control sample (docs/controllers.md).

    python benchmarks/bench_controller.py [--repeat 3]

lower-fast (3 s: 600 samples of 5 ms, 3000 plant steps) at 0 kg, one machine and a batch of 16
on one thread, with: the built-in baseline (compiled inside the sample), the baseline through
the interface (the sample split at the command, the run loop a generator, a Python call that
copies one array), a PI in Python (numpy over the machines), the same PI as a numba function
(:class:`~skidsteer.run.controller.CompiledController`), and the predictive controller through
the interface (its governor in Python, one call per machine). Each figure is the best of
``--repeat`` runs after one warm-up; the added cost per sample is the run's wall time less the
built-in's, over the samples (on a loaded machine the run walls are noisy: the controller's
own call, timed alone on made-up inputs, is the steadier figure); the ratios are of one run
of this script (timings on this shared 2-core machine vary by some 30 % between runs).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from skidsteer.run.batch import simulate_batch
from skidsteer.run.control_sample import IO_COLUMNS
from skidsteer.run.controller import (
    BaselineController,
    CompiledController,
    Controller,
    PredictiveController,
)
from skidsteer.run.simulation import simulate

KP, KI, DP_SET = 0.02 / 1e5, 0.5 / 1e5, 10e5


class PythonPI(Controller):
    name = "pi-python"

    def start(self, setup):
        self.vmax, self.T = setup.displacement_max_m3, setup.period_s
        self.integral = np.zeros(setup.n_machines)

    def command_m3(self, s):
        ff = s.feedforward_m3 / self.vmax
        e = DP_SET - s.dp_meas_pa
        low = ff < 0.0
        self.integral = np.where(low, np.clip(self.integral + KI * self.T * e, 0.0, 1.0), 0.0)
        u = np.where(low, np.minimum(ff + KP * e + self.integral, 0.0), ff)
        return np.clip(u, -1.0, 1.0) * self.vmax


@njit(cache=True)
def _pi_kernel(io, state, c, out):
    ff_col, pa_col, pb_col, vmax, T = int(c[0]), int(c[1]), int(c[2]), c[3], c[4]
    for m in range(io.shape[0]):
        ff = io[m, ff_col] / vmax
        e = DP_SET - (io[m, pa_col] - io[m, pb_col])
        if ff < 0.0:
            state[m, 0] = min(max(state[m, 0] + KI * T * e, 0.0), 1.0)
            u = min(ff + KP * e + state[m, 0], 0.0)
        else:
            state[m, 0] = 0.0
            u = ff
        out[m] = min(max(u, -1.0), 1.0) * vmax


def numba_pi() -> CompiledController:
    cols = [IO_COLUMNS.index(c) for c in ("feedforward_m3", "p_a_meas_pa", "p_b_meas_pa")]
    return CompiledController(_pi_kernel, 1, (*cols, 28e-6, 0.005), name="pi-numba")


CASES = {
    "built-in baseline (compiled sample)": lambda: "baseline",
    "baseline through the interface": BaselineController,
    "PI in Python (numpy)": PythonPI,
    "PI as a numba function": numba_pi,
    "predictive through the interface (Python governor)": PredictiveController,
}


def best_wall(fn, repeat: int) -> float:
    fn()  # warm-up: numba's compilation, caches
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def call_cost_us(make, n: int, calls: int = 2000) -> float:
    """One ``command_m3`` call over ``n`` machines on made-up inputs, best of five batches."""
    from skidsteer.run.controller import ControlInputs, ControllerSetup
    from skidsteer.run.params import RunParams

    rp = RunParams()
    ctl = make()
    ctl.start(ControllerSetup(n, rp, 0.005, 28e-6, 0.206, np.zeros((n, 6)), ()))
    io = np.zeros((n, len(IO_COLUMNS) + 1))
    s = ControlInputs(io)
    s.feedforward_m3[:] = -14e-6
    s.p_a_meas_pa[:] = 25e5
    s.p_b_meas_pa[:] = 20e5
    ctl.command_m3(s)
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(calls):
            ctl.command_m3(s)
        best = min(best, (time.perf_counter() - t) / calls)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    samples = 600
    print("The controller's own call (command_m3 on made-up inputs), us:")
    print("| controller | 1 machine | 16 machines |")
    print("| --- | --- | --- |")
    for label, make in list(CASES.items())[1:4]:
        one, many = call_cost_us(make, 1), call_cost_us(make, 16)
        print(f"| {label} | {one:.1f} | {many:.1f} |")
    for n in (1, 16):
        print(
            f"\n{n} machine{'s' if n > 1 else ''}, the whole run (lower-fast, {samples} samples):"
        )
        print("| controller | run wall s | / built-in | added per sample us |")
        print("| --- | --- | --- | --- |")
        base = None
        for label, make in CASES.items():
            if n == 1:
                fn = lambda make=make: simulate("lower-fast", 0.0, controller=make())  # noqa: E731
            else:
                fn = lambda make=make, n=n: simulate_batch(  # noqa: E731
                    "lower-fast", [0.0] * n, controller=make(), threads=1
                )
            wall = best_wall(fn, args.repeat)
            base = wall if base is None else base
            added = (wall - base) / samples * 1e6
            print(f"| {label} | {wall:.3f} | {wall / base:.2f} | {added:.0f} |")


if __name__ == "__main__":
    main()
