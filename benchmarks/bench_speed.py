"""Every figure of issue 9 (speed) in one table, measured in this one run on this machine.

    python benchmarks/bench_speed.py                 # everything (about ten seconds)
    python benchmarks/bench_speed.py --payloads 16   # a smaller sweep
    python benchmarks/bench_speed.py --skip-sweep --skip-accuracy

Rows (each a ratio of two timings taken here, so machine speed cancels):

1. coupled step / bare step: ``simulate()``'s loop time per plant step (hydraulics in the
   compiled MuJoCo callback, control, observer, logging to memory; and the same with the Python
   callbacks, ``simulation.native=0``) against a bare ``mj_step`` of the same
   multibody model driven from a Python loop (lift force held in ``ctrl``, no callbacks); also
   the real-time factor, and the accuracy that speed is bought at (max |dp| against a dt/8
   reference over the lift-and-lower cycle of tests/test_hydraulics.py).
2. sweep of N payloads: N ``simulate()`` calls one after another against
   :func:`skidsteer.run.batch.simulate_batch` (machines in one MuJoCo model each with its compiled
   circuit, the observers compiled over machines; by default on one thread per CPU, and on one
   thread) and against the batch split over processes; the floor under it (MuJoCo alone
   stepping the fleet); the results' largest difference from the single runs, relative to each
   signal's largest magnitude; and the same comparison for a Monte-Carlo over the plant (64
   machines, each its own bulk modulus and seal friction) and for 64 random commands.
3. observer: one streaming ``PredictiveObserver.update`` (microseconds) and a batch replay of a
   10 s recording (milliseconds).
4. recording: ``save_run`` (MCAP) of a 10 s run as a share of that run's ``simulate()``.

Not a test: nothing is asserted; the exit status is 0 unless something fails.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import mujoco
import numpy as np

from hydraulics.circuit import HydraulicParams
from observer.predictive import PredictiveObserver
from skidsteer.machine.multibody import Machine
from skidsteer.records.run_file import save_run
from skidsteer.run.operator import JoystickProfile
from skidsteer.run.scenarios import Scenario, resolve
from skidsteer.run.simulation import simulate
from skidsteer.studies.evaluation import replay_recording

try:  # absent before issue 9
    from hydraulics.circuit import linearly_implicit_step_fd, step_constants, step_kernel
    from skidsteer.run import batch
except ImportError:  # pragma: no cover - the "before" column
    batch = step_kernel = None

SCENARIO = "lower-fast"

# 10 s: raise from lowered, hold, lower fast twice (pump-mode switching), as in bench_view.py.
TEN_SECONDS = Scenario(
    "ten-seconds",
    "raise, hold, lower fast twice",
    JoystickProfile.from_points(
        [
            [0.0, 0.0],
            [0.3, 0.0],
            [0.8, 1.0],
            [3.0, 1.0],
            [3.3, 0.0],
            [3.8, 0.0],
            [4.3, -1.0],
            [5.6, -1.0],
            [5.9, 0.0],
            [6.3, 0.0],
            [6.8, 1.0],
            [7.8, 1.0],
            [8.1, 0.0],
            [8.3, -1.0],
            [9.4, -1.0],
            [9.7, 0.0],
        ]
    ),
    duration_s=10.0,
    start_fraction=0.05,
)


def best_of(fn, repeat: int) -> float:
    return min(_timed(fn) for _ in range(repeat))


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def bare_step_us(payload_kg: float, steps: int, repeat: int) -> float:
    """mj_step of the loader model from a Python loop, the boom held by a constant ctrl."""
    mach = Machine(payload_kg)
    m, d = mach.model, mach.data
    lo, hi = mach.lift_range_rad()
    mach.pose(0.5 * (lo + hi))
    force = mach.load_force_n() / len(mach.lift_actuator_ids)
    for i in mach.lift_actuator_ids:
        d.ctrl[i] = force
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    step = mujoco.mj_step

    def loop():
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        for _ in range(steps):
            step(m, d)

    return best_of(loop, repeat) / steps * 1e6


def coupled(payload_kg: float, repeat: int, native: float = 1.0):
    """Loop time per plant step, the real-time factor, and the part of the step spent in
    ``mj_step`` (MuJoCo with the circuit's callbacks) of the fastest run."""
    ov = {"simulation.native": native}
    runs = [simulate(SCENARIO, payload_kg=payload_kg, overrides=ov) for _ in range(repeat)]
    best = min(runs, key=lambda r: r.wall_s)
    n = best.boom["t_s"].size
    wall = best.wall_s
    stepping = best.extra.get("stepping_s", float("nan"))  # absent before the split was logged
    return wall / n * 1e6, best.scenario.duration_s / wall, stepping / n * 1e6


def compiled_circuit_step_us(repeat: int) -> float:
    """One circuit step alone as the native callback runs it (numba, in a compiled loop)."""
    from numba import njit

    from hydraulics.native import step_kernel_native

    c = np.array(step_constants(HydraulicParams()))

    @njit
    def loop(n, c):
        acc = 0.0
        for i in range(n):  # the state moves a little, so nothing is hoisted out of the loop
            r = step_kernel_native(
                2e-5, 9e6 + i * 1e-3, 2.3e6, 2.2e6, 0.01, 0.9, 1.5e-5, 0.3, -0.1, 1e-3, c
            )
            acc += r[1]
        return acc

    loop(10, c)
    n = 100_000
    return best_of(lambda: loop(n, c), repeat) / n * 1e6


def circuit_step_us(repeat: int) -> tuple[float, float]:
    """One circuit step alone: on Python floats and the reference (FD Jacobian, numpy)."""
    p = HydraulicParams()
    c = step_constants(p)
    s = [2e-5, 9e6, 2.3e6, 2.2e6, 0.01, 0.9]
    n = 5000

    def fast():
        for _ in range(n):
            step_kernel(*s, 1.5e-5, 0.3, -0.1, 1e-3, c)

    state = np.array(s)

    def reference():
        for _ in range(n // 10):
            linearly_implicit_step_fd(state, 1.5e-5, 0.3, -0.1, 1e-3, p)

    return best_of(fast, repeat) / n * 1e6, best_of(reference, repeat) / (n // 10) * 1e6


def accuracy_bar() -> float:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from test_hydraulics import _cycle

    dt = 1e-3
    coarse = simulate(_cycle(), overrides={"simulation.timestep_s": dt})
    fine = simulate(_cycle(), overrides={"simulation.timestep_s": dt / 8})
    dp = np.interp(fine.boom["t_s"], coarse.boom["t_s"], coarse.boom["dp_pa"])
    return float(np.max(np.abs(dp - fine.boom["dp_pa"]))) / 1e5


def max_relative_difference(a, b) -> float:
    """Largest |a - b| over every signal of two runs, relative to that signal's largest |b|."""
    worst = 0.0
    groups = [(a.boom, b.boom), (a.observer, b.observer)]
    groups.append(
        ({"pos": a.tf_pos, "quat": a.tf_quat_wxyz}, {"pos": b.tf_pos, "quat": b.tf_quat_wxyz})
    )
    for ga, gb in groups:
        for k in gb:
            x = np.asarray(ga[k], dtype=float)
            y = np.asarray(gb[k], dtype=float)
            scale = float(np.max(np.abs(y))) if y.size else 0.0
            if scale > 0.0:
                worst = max(worst, float(np.max(np.abs(x - y))) / scale)
    return worst


def other_sweeps(n: int) -> list[tuple[str, float, float, bool]]:
    """Sweeps of the plant (Monte-Carlo over bulk modulus and seal friction) and of commands
    (random lowering profiles): (label, one by one s, one batch s, bit-identical)."""
    rng = np.random.default_rng(1)
    plants = [
        {"hydraulics.bulk_modulus_pa": k, "hydraulics.friction.coulomb_n": f}
        for k, f in zip(rng.uniform(0.96e9, 1.44e9, n), rng.uniform(1050.0, 1950.0, n))
    ]
    commands = [
        Scenario(
            f"lower-{i}",
            "random lowering",
            JoystickProfile.from_points(
                [[0.0, 0.0], [0.3, 0.0], [0.3 + r, -depth], [1.6, -depth], [1.9, 0.0]]
            ),
            duration_s=2.2,
            start_fraction=0.9,
        )
        for i, (depth, r) in enumerate(zip(rng.uniform(0.3, 1.0, n), rng.uniform(0.05, 1.0, n)))
    ]
    out = []
    jobs = [
        (
            f"{n} plants (Monte-Carlo, {SCENARIO} 0 kg)",
            lambda: [simulate(SCENARIO, plant_overrides=po) for po in plants],
            lambda: batch.simulate_batch(SCENARIO, [0.0] * n, plant_overrides=plants),
        ),
        (
            f"{n} commands (random lowering, 0 kg)",
            lambda: [simulate(sc) for sc in commands],
            lambda: batch.simulate_batch(commands, [0.0] * n),
        ),
    ]
    for label, singles, batched in jobs:
        t0 = time.perf_counter()
        one_by_one = singles()
        t_single = time.perf_counter() - t0
        t_batch = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            runs = batched()
            t_batch = min(t_batch, time.perf_counter() - t0)
        same = all(max_relative_difference(r, s) == 0.0 for r, s in zip(runs, one_by_one))
        out.append((label, t_single, t_batch, same))
    return out


def sweep_figures(n_payloads: int, workers: int):
    payloads = [float(p) for p in np.linspace(0.0, 840.0, n_payloads)]
    sc = resolve(SCENARIO)
    t0 = time.perf_counter()
    singles = [simulate(sc, payload_kg=p) for p in payloads]
    out = {"sequential_s": time.perf_counter() - t0}
    with ProcessPoolExecutor(workers) as ex:
        list(ex.map(_warm, range(workers)))
        t0 = time.perf_counter()
        list(ex.map(_simulate_payload, payloads))
        out["processes_s"] = time.perf_counter() - t0
        if batch is None:
            return out
        t0 = time.perf_counter()
        batch.simulate_batch(sc, payloads, executor=ex, chunks=workers)
        out["batch_processes_s"] = time.perf_counter() - t0
    # Best of three, after a collection: the 64 single runs held above otherwise slow the first
    # batch by tens of percent (allocation and GC), which is not the batch's cost.
    import gc

    out["batch_s"] = out["batch_1_thread_s"] = float("inf")
    for _ in range(3):
        gc.collect()
        t0 = time.perf_counter()
        runs = batch.simulate_batch(sc, payloads)
        out["batch_s"] = min(out["batch_s"], time.perf_counter() - t0)
        if hasattr(batch, "default_threads"):
            gc.collect()
            t0 = time.perf_counter()
            one = batch.simulate_batch(sc, payloads, threads=1)
            t_one = time.perf_counter() - t0
            if t_one < out["batch_1_thread_s"]:
                out["batch_1_thread_s"] = t_one
                out["batch_1_thread_stepping_s"] = sum(
                    r.extra.get("stepping_s", float("nan")) for r in one
                )
    if hasattr(batch, "default_threads"):
        out["threads"] = batch.default_threads(n_payloads)
        out["fleet_bare_s"] = fleet_bare_s(payloads, int(round(sc.duration_s / 1e-3)))
    out["max_rel_diff"] = max(max_relative_difference(r, s) for r, s in zip(runs, singles))
    out["not_identical"] = sorted(
        {
            k
            for r, s in zip(runs, singles)
            for k in s.boom
            if not np.array_equal(r.boom[k], s.boom[k])
        }
        | {
            k
            for r, s in zip(runs, singles)
            for k in s.observer
            if not np.array_equal(r.observer[k], s.observer[k])
        }
    )
    return out


def fleet_bare_s(payloads: list[float], steps: int) -> float:
    """The floor under any batch: MuJoCo alone stepping the 64-machine fleet model (each boom
    held by a constant generalised force, no callbacks, no Python between the steps)."""
    from skidsteer.machine.fleet import Fleet

    fleet = Fleet(payloads, 1e-3)
    m, d = fleet.model, fleet.data
    lo, hi = fleet.lift_range_rad
    fleet.pose(0.5 * (lo + hi))
    d.qfrc_applied[:] = d.qfrc_bias
    qpos = d.qpos.copy()

    def loop():
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        mujoco.mj_step(m, d, nstep=steps)

    return best_of(loop, 3)


def _warm(_: int) -> None:
    simulate("hold", payload_kg=0.0)


def _simulate_payload(p: float) -> None:
    simulate(SCENARIO, payload_kg=p)


def observer_figures(repeat: int):
    run = simulate(TEN_SECONDS)
    b = run.boom
    idx = np.arange(0, b["t_s"].size, 5)
    y = np.column_stack([b["disp_m3"][idx], b["p_a_pa"][idx], b["p_b_pa"][idx]])
    u = b["disp_cmd_m3"][idx]
    x = b["x_m"][idx]
    n = PredictiveObserver(HydraulicParams(), run.params.observer).n
    u_pad = np.concatenate([u, np.full(n, u[-1])])
    futures = [u_pad[k + 1 : k + n] for k in range(len(u))]

    def stream():
        obs = PredictiveObserver(run.params.hydraulics, run.params.observer)
        t0 = time.perf_counter()
        for k in range(len(u)):
            obs.update(y[k], u[k], futures[k], x[k])
        return (time.perf_counter() - t0) / len(u)

    update_us = min(stream() for _ in range(repeat)) * 1e6

    def replay():
        replay_recording(b, run.observer["t_s"], run.params, run.params.observer)

    replay_ms = best_of(replay, repeat) * 1e3
    return update_us, replay_ms, run


def recording_share(run, repeat: int):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        write_s = best_of(lambda: save_run(run, path), repeat)
    t0 = time.perf_counter()
    simulate(TEN_SECONDS)
    run_s = time.perf_counter() - t0
    return write_s, run_s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payloads", type=int, default=64, help="sweep size (default 64)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats; the best is reported")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    args = ap.parse_args(argv)

    rows: list[tuple[str, str, str]] = []
    # Interleaved, best of each: both figures see the same state of this (shared) machine.
    bare, step_us, rtf = float("inf"), float("inf"), 0.0
    py_us, py_rtf = float("inf"), 0.0
    coupled(0.0, 1)  # load the compiled callback (numba's cache) outside the timing
    for _ in range(args.repeat):
        bare = min(bare, bare_step_us(0.0, 3000, 3))
        us, r, in_step = coupled(0.0, 1)
        if us < step_us:
            step_us, stepping_us = us, in_step
        rtf = max(rtf, r)
        us, r, _ = coupled(0.0, 1, native=0.0)
        py_us, py_rtf = min(py_us, us), max(py_rtf, r)
    rows.append(("bare mj_step (Python loop)", f"{bare:.2f} us", ""))
    rows.append((f"coupled step ({SCENARIO}, 0 kg), whole loop", f"{step_us:.2f} us", ""))
    rows.append(("1. coupled / bare", f"{step_us / bare:.1f} x", "<= 1.5 x"))
    rows.append(
        (
            "   of it in mj_step (MuJoCo + the compiled circuit)",
            f"{stepping_us:.2f} us = {stepping_us / bare:.1f} x bare",
            "",
        )
    )
    rows.append(
        ("   of it in Python (control sample, /tf, events)", f"{step_us - stepping_us:.2f} us", "")
    )
    rows.append(("   real-time factor", f"{rtf:.1f} x real time", ""))
    rows.append(("   coupled, Python callbacks (simulation.native=0)", f"{py_us:.2f} us", ""))
    rows.append(("   Python callbacks / bare", f"{py_us / bare:.1f} x", ""))
    rows.append(("   real-time factor, Python callbacks", f"{py_rtf:.1f} x real time", ""))
    if step_kernel is not None:
        fast_us, ref_us = circuit_step_us(args.repeat)
        rows.append(
            (
                "   circuit step alone, compiled",
                f"{compiled_circuit_step_us(args.repeat):.2f} us",
                "",
            )
        )
        rows.append(("   circuit step alone, Python floats", f"{fast_us:.2f} us", ""))
        rows.append(("   circuit step alone: FD-Jacobian reference", f"{ref_us:.1f} us", ""))
    if not args.skip_accuracy:
        rows.append(
            ("   dp error vs dt/8 (lift-lower cycle)", f"{accuracy_bar():.3f} bar", "<= 0.5")
        )

    if not args.skip_sweep:
        s = sweep_figures(args.payloads, args.workers)
        n = args.payloads
        rows.append((f"{n} single runs one after another", f"{s['sequential_s']:.2f} s", ""))
        seq = s["sequential_s"]
        rows.append(
            (f"{n} single runs on {args.workers} processes", f"{s['processes_s']:.2f} s", "")
        )
        rows.append(
            ("   sequential / single runs on processes", f"{seq / s['processes_s']:.1f} x", "")
        )
        if "batch_s" in s:
            threads = s.get("threads", 1)
            rows.append(
                (f"batch of {n} (one process, {threads} threads)", f"{s['batch_s']:.2f} s", "")
            )
            if "fleet_bare_s" in s:
                rows.append((f"batch of {n} (one thread)", f"{s['batch_1_thread_s']:.2f} s", ""))
                rows.append(
                    (
                        f"   floor: MuJoCo alone, {n} machines, one thread",
                        f"{s['fleet_bare_s']:.2f} s",
                        "",
                    )
                )
                one, bare_fleet = s["batch_1_thread_s"], s["fleet_bare_s"]
                rows.append(
                    ("   floor / batch (one thread)", f"{100 * bare_fleet / one:.0f} %", ">= 75 %")
                )
                stepping = s["batch_1_thread_stepping_s"]
                rows.append(
                    (
                        f"   of the batch in mj_step (MuJoCo + {n} compiled circuits)",
                        f"{stepping:.2f} s = {stepping / bare_fleet:.1f} x the floor",
                        "",
                    )
                )
            rows.append(
                (f"batch of {n} on {args.workers} processes", f"{s['batch_processes_s']:.2f} s", "")
            )
            rows.append(("2. sequential / batch", f"{seq / s['batch_s']:.1f} x", ">= 8 x"))
            rows.append(
                (
                    "   sequential / batch on processes",
                    f"{seq / s['batch_processes_s']:.1f} x",
                    ">= 8 x",
                )
            )
            rows.append(
                ("   batch vs single, max rel. difference", f"{s['max_rel_diff']:.1e}", "<= 1e-9")
            )
            rows.append(
                (
                    "   signals not bit-identical",
                    ", ".join(s["not_identical"]) or "none",
                    "",
                )
            )

        if "threads" in s:  # per-machine plants and scenarios
            for label, t_single, t_batch, same in other_sweeps(n):
                rows.append(
                    (
                        f"{label}: one by one / batch",
                        f"{t_single:.2f} / {t_batch:.2f} s = {t_single / t_batch:.1f} x",
                        "bit-identical" if same else "DIFFERENT",
                    )
                )

    update_us, replay_ms, run10 = observer_figures(args.repeat)
    rows.append(("3. observer streaming update", f"{update_us:.1f} us", "<= 20 us"))
    rows.append(("   observer replay of 10 s", f"{replay_ms:.1f} ms", "<= 20 ms"))
    write_s, run_s = recording_share(run10, args.repeat)
    rows.append(("   simulate() of 10 s (whole call)", f"{run_s * 1e3:.0f} ms", ""))
    rows.append(("   save_run() of it (MCAP)", f"{write_s * 1e3:.0f} ms", ""))
    rows.append(("4. recording / run", f"{100 * write_s / run_s:.1f} %", "<= 10 %"))

    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"{'figure':<{w0}}  {'value':>{w1}}  target")
    print("-" * (w0 + w1 + 10))
    for name, value, target in rows:
        print(f"{name:<{w0}}  {value:>{w1}}  {target}")
    print(
        f"\nmujoco {mujoco.__version__}, numpy {np.__version__}, Python "
        f"{sys.version.split()[0]}, {os.cpu_count()} CPUs; timings are the best of {args.repeat}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
