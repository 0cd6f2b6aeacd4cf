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
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import mujoco
import numpy as np

from hydraulics.circuit import (
    HydraulicParams,
    linearly_implicit_step_fd,
    step_constants,
    step_kernel,
    step_kernel_fd,
)
from observer.predictive import PredictiveObserver
from skidsteer.machine.multibody import Machine
from skidsteer.machine.timers import stage_timers
from skidsteer.records.run_file import save_run
from skidsteer.run import batch
from skidsteer.run.operator import JoystickProfile
from skidsteer.run.scenarios import Scenario, resolve
from skidsteer.run.simulation import simulate
from skidsteer.studies.evaluation import replay_recording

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


def bare_nstep_us(payload_kg: float, steps: int, repeat: int, timers: bool) -> float:
    """MuJoCo alone stepping the run's own model (a fleet of one machine, no callbacks) in one
    ``mj_step(nstep)`` call, with MuJoCo's stage timers on or off."""
    with stage_timers(timers):
        return fleet_bare_s([payload_kg], steps, repeat) / steps * 1e6


def coupled(payload_kg: float, repeat: int, native: float = 1.0, timers: float = 0.0):
    """Loop time per plant step, the real-time factor, and the part of the step spent in
    ``mj_step`` (MuJoCo with the circuit's callbacks) of the fastest run."""
    ov = {"simulation.native": native, "simulation.stage_timers": timers}
    runs = [simulate(SCENARIO, payload_kg=payload_kg, overrides=ov) for _ in range(repeat)]
    best = min(runs, key=lambda r: r.wall_s)
    n = best.boom["t_s"].size
    wall = best.wall_s
    stepping = best.extra["stepping_s"]
    return wall / n * 1e6, best.scenario.duration_s / wall, stepping / n * 1e6


def _run_inputs():
    """The circuit's states and inputs over lower-fast at 0 kg, every step: (states (T, 8),
    command, piston position, velocity)."""
    run = simulate(SCENARIO, payload_kg=0.0)
    b = run.boom
    states = np.ascontiguousarray(run.extra["circuit_state"])
    return states, b["disp_cmd_m3"].copy(), b["x_m"].copy(), b["v_mps"].copy()


def compiled_circuit_step_us(repeat: int) -> tuple[float, float]:
    """One circuit step as the native callback runs it (numba, in a compiled loop over the
    states of a lower-fast run, 0 kg): the closed-form Jacobian and the forward-difference
    one (the step before it), interleaved, best of each."""
    from numba import njit

    from hydraulics.native import compiled_step_kernel

    c = np.array(step_constants(HydraulicParams()))
    s, cmd, x, v = _run_inputs()

    def make(kernel):
        @njit
        def loop(s, cmd, x, v, c):
            acc = 0.0
            for i in range(s.shape[0]):
                r = kernel(
                    s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 4], s[i, 5], s[i, 6], s[i, 7],
                    cmd[i], x[i], v[i], 1e-3, c,
                )  # fmt: skip
                acc += r[1]
            return acc

        loop(s[:2], cmd, x, v, c)
        return loop

    closed, fd = make(compiled_step_kernel(False)), make(compiled_step_kernel(True))
    best = {closed: float("inf"), fd: float("inf")}
    for _ in range(repeat):
        for loop in best:
            best[loop] = min(best[loop], best_of(lambda f=loop: f(s, cmd, x, v, c), 3))
    n = s.shape[0]
    return best[closed] / n * 1e6, best[fd] / n * 1e6


def circuit_step_us(repeat: int) -> tuple[float, float, float]:
    """One circuit step alone on Python floats (closed-form and forward-difference Jacobian)
    and the reference (FD Jacobian, numpy), over every 10th state of a lower-fast run."""
    p = HydraulicParams()
    c = step_constants(p)
    s, cmd, x, v = _run_inputs()
    rows = [(tuple(s[i].tolist()), cmd[i], x[i], v[i]) for i in range(0, s.shape[0], 10)]

    def python(kernel):
        def loop():
            for state, u, xi, vi in rows:
                kernel(*state, u, xi, vi, 1e-3, c)

        return best_of(loop, repeat) / len(rows) * 1e6

    def reference():
        for state, u, xi, vi in rows[::10]:
            linearly_implicit_step_fd(np.array(state), u, xi, vi, 1e-3, p)

    ref_us = best_of(reference, repeat) / len(rows[::10]) * 1e6
    return python(step_kernel), python(step_kernel_fd), ref_us


def _skidsteer() -> list[str]:
    """The ``skidsteer`` program as installed beside this interpreter (else ``-m``)."""
    exe = Path(sys.executable).parent / "skidsteer"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "skidsteer.cli"]


def command_s(args: list[str], repeat: int, env: dict[str, str] | None = None) -> float:
    """Wall time of a ``skidsteer`` command in a fresh process, best of ``repeat``."""

    def once():
        subprocess.run(_skidsteer() + args, check=True, env=env, capture_output=True)

    return best_of(once, repeat)


def command_figures(repeat: int, fresh_setup: bool) -> dict[str, float]:
    """What a user waits for: ``skidsteer --help``, a run on a warm cache, and (with
    ``fresh_setup``) the README's set-up (``skidsteer warm-up`` on an empty numba cache) and
    the first command after it."""
    with tempfile.TemporaryDirectory() as tmp:
        out_mcap = str(Path(tmp) / "x.mcap")
        run = ["run", SCENARIO, "--payload-kg", "0", "--out", out_mcap]
        command_s(run, 1)  # the warm cache
        out = {"help_s": command_s(["--help"], repeat), "run_s": command_s(run, repeat)}
        if fresh_setup:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
            out["warm_up_s"] = command_s(["warm-up", "--quiet"], 1, env)
            out["first_run_s"] = command_s(run, 1, env)
    return out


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
        gc.collect()
        t0 = time.perf_counter()
        one = batch.simulate_batch(sc, payloads, threads=1)
        t_one = time.perf_counter() - t0
        if t_one < out["batch_1_thread_s"]:
            out["batch_1_thread_s"] = t_one
            out["batch_1_thread_stepping_s"] = sum(r.extra["stepping_s"] for r in one)
    out["threads"] = batch.default_threads(n_payloads)
    steps = int(round(sc.duration_s / 1e-3))
    for timers in (False, True):
        with stage_timers(timers):
            out[f"fleet_bare_timers_{int(timers)}_s"] = fleet_bare_s(payloads, steps)
    out["fleet_bare_s"] = out["fleet_bare_timers_0_s"]  # as the batch runs: timers off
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


def fleet_bare_s(payloads: list[float], steps: int, repeat: int = 3) -> float:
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

    return best_of(loop, repeat)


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


def peer_rows(repeat: int) -> list[tuple[str, str, str]]:
    """The peers side by side with a run: wall time per simulated second of each."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from peer_exudyn import exudyn_s_per_simulated_s
    from peer_lsoda import lsoda_s_per_simulated_s

    duration = resolve(SCENARIO).duration_s
    ours = min(simulate(SCENARIO).wall_s for _ in range(repeat)) / duration
    rows = [(f"a run ({SCENARIO}, 0 kg) per simulated second", f"{ours * 1e3:.1f} ms", "")]
    try:
        exudyn = min(exudyn_s_per_simulated_s(duration) for _ in range(repeat))
    except ImportError:
        rows.append(("EXUDYN's hydraulic actuator (peer_exudyn.py)", "not installed", ""))
    else:
        rows.append(("EXUDYN's hydraulic actuator per simulated s", f"{exudyn * 1e3:.1f} ms", ""))
        rows.append(("   EXUDYN / a run", f"{exudyn / ours:.1f} x", ">= 3 x"))
    lsoda, _, nfev, ok = lsoda_s_per_simulated_s(duration)
    label = f"scipy LSODA, the same circuit, per simulated s ({nfev} right-hand sides)"
    rows.append((label, f"{lsoda:.2f} s", "" if ok else "FAILED"))
    rows.append(("   LSODA / a run", f"{lsoda / ours:.0f} x", ">= 10 x"))
    return rows


def single_run_rows(repeat: int) -> list[tuple[str, str, str]]:
    """A single run against MuJoCo alone stepping the same model, interleaved, best of each:
    every figure sees the same state of this (shared) machine."""
    steps = 3000
    bare_loop = bare_on = bare_off = step_us = on_us = py_us = float("inf")
    rtf = py_rtf = 0.0
    coupled(0.0, 1)  # load the compiled callback (numba's cache) outside the timing
    for _ in range(repeat):
        bare_loop = min(bare_loop, bare_step_us(0.0, steps, 3))
        bare_on = min(bare_on, bare_nstep_us(0.0, steps, 3, timers=True))
        bare_off = min(bare_off, bare_nstep_us(0.0, steps, 3, timers=False))
        us, r, in_step = coupled(0.0, 1)
        if us < step_us:
            step_us, stepping_us = us, in_step
        rtf = max(rtf, r)
        on_us = min(on_us, coupled(0.0, 1, timers=1.0)[0])
        us, r, _ = coupled(0.0, 1, native=0.0)
        py_us, py_rtf = min(py_us, us), max(py_rtf, r)
    return [
        ("bare mj_step, one mj_step(nstep) call (timers off)", f"{bare_off:.2f} us", ""),
        ("bare mj_step, one mj_step(nstep) call (timers on)", f"{bare_on:.2f} us", ""),
        ("   MuJoCo's stage timers: bare step on / off", f"{bare_on / bare_off:.2f} x", ""),
        ("bare mj_step from a Python loop (timers on)", f"{bare_loop:.2f} us", ""),
        (f"single run ({SCENARIO}, 0 kg), whole loop per step", f"{step_us:.2f} us", ""),
        ("1. single run / bare nstep (both timers off)", f"{step_us / bare_off:.2f} x", "<= 1.5 x"),
        ("   single run / bare nstep (MuJoCo's timers on)", f"{step_us / bare_on:.2f} x", ""),
        (
            "   of it in mj_step (MuJoCo, the compiled circuit and control)",
            f"{stepping_us:.2f} us = {stepping_us / bare_off:.2f} x bare",
            "",
        ),
        ("   of it in Python (mj_step calls, checks)", f"{step_us - stepping_us:.2f} us", ""),
        ("   the run with MuJoCo's timers on / off", f"{on_us / step_us:.2f} x", ""),
        ("   real-time factor", f"{rtf:.0f} x real time", ""),
        ("   single run, Python callbacks (simulation.native=0)", f"{py_us:.2f} us", ""),
        ("   Python callbacks / bare", f"{py_us / bare_off:.1f} x", ""),
        ("   real-time factor, Python callbacks", f"{py_rtf:.1f} x real time", ""),
    ]


def circuit_rows(repeat: int) -> list[tuple[str, str, str]]:
    closed_us, fd_us = compiled_circuit_step_us(repeat)
    py_closed, py_fd, ref_us = circuit_step_us(repeat)
    return [
        ("circuit step alone, compiled, closed-form Jacobian", f"{closed_us:.2f} us", ""),
        ("circuit step alone, compiled, forward differences", f"{fd_us:.2f} us", ""),
        ("   forward differences / closed form", f"{fd_us / closed_us:.2f} x", ""),
        ("circuit step alone, Python floats (closed form)", f"{py_closed:.1f} us", ""),
        ("circuit step alone, Python floats (forward differences)", f"{py_fd:.1f} us", ""),
        ("circuit step alone: FD-Jacobian reference (numpy)", f"{ref_us:.0f} us", ""),
    ]


def command_rows(repeat: int, fresh_setup: bool) -> list[tuple[str, str, str]]:
    c = command_figures(repeat, fresh_setup)
    run = f"skidsteer run {SCENARIO} --payload-kg 0 --out x.mcap (warm cache)"
    rows = [
        ("skidsteer --help (wall)", f"{c['help_s']:.2f} s", "<= 0.3 s"),
        (run, f"{c['run_s']:.2f} s", "<= 1.0 s"),
    ]
    if fresh_setup:
        rows.append(
            ("skidsteer warm-up, empty numba cache (set-up)", f"{c['warm_up_s']:.1f} s", "")
        )
        rows.append(
            ("   the first command after it (that run)", f"{c['first_run_s']:.2f} s", "<= 10 s")
        )
    return rows


def sweep_rows(n: int, workers: int) -> list[tuple[str, str, str]]:
    s = sweep_figures(n, workers)
    seq = s["sequential_s"]
    one, bare_fleet = s["batch_1_thread_s"], s["fleet_bare_s"]
    stepping = s["batch_1_thread_stepping_s"]
    on_off = s["fleet_bare_timers_1_s"] / s["fleet_bare_timers_0_s"]
    rows = [
        (f"{n} single runs one after another", f"{seq:.2f} s", ""),
        (f"{n} single runs on {workers} processes", f"{s['processes_s']:.2f} s", ""),
        ("   sequential / single runs on processes", f"{seq / s['processes_s']:.1f} x", ""),
        (f"batch of {n} (one process, {s['threads']} threads)", f"{s['batch_s']:.2f} s", ""),
        (f"batch of {n} (one thread)", f"{one:.2f} s", ""),
        (f"   floor: MuJoCo alone, {n} machines, one thread", f"{bare_fleet:.2f} s", ""),
        ("   the floor with MuJoCo's timers on / off", f"{on_off:.2f} x", ""),
        ("   floor / batch (one thread)", f"{100 * bare_fleet / one:.0f} %", ">= 35 %"),
        (
            f"   of the batch in mj_step (MuJoCo + {n} compiled circuits)",
            f"{stepping:.2f} s = {stepping / bare_fleet:.2f} x the floor",
            "",
        ),
        ("   of it outside mj_step (set-up, samples, signals)", f"{one - stepping:.2f} s", ""),
        (f"batch of {n} on {workers} processes", f"{s['batch_processes_s']:.2f} s", ""),
        ("2. sequential / batch", f"{seq / s['batch_s']:.1f} x", ""),
        ("   sequential / batch on processes", f"{seq / s['batch_processes_s']:.1f} x", ""),
        ("   batch vs single, max rel. difference", f"{s['max_rel_diff']:.1e}", "<= 1e-9"),
        ("   signals not bit-identical", ", ".join(s["not_identical"]) or "none", ""),
    ]
    for label, t_single, t_batch, same in other_sweeps(n):
        rows.append(
            (
                f"{label}: one by one / batch",
                f"{t_single:.2f} / {t_batch:.2f} s = {t_single / t_batch:.1f} x",
                "bit-identical" if same else "DIFFERENT",
            )
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payloads", type=int, default=64, help="sweep size (default 64)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats; the best is reported")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument("--skip-setup", action="store_true", help="no set-up on an empty cache")
    ap.add_argument("--skip-peers", action="store_true")
    args = ap.parse_args(argv)

    rows = single_run_rows(args.repeat) + circuit_rows(args.repeat)
    if not args.skip_accuracy:
        rows.append(
            ("   dp error vs dt/8 (lift-lower cycle)", f"{accuracy_bar():.3f} bar", "<= 0.5 bar")
        )
    rows += command_rows(args.repeat, not args.skip_setup)
    if not args.skip_sweep:
        rows += sweep_rows(args.payloads, args.workers)
    if not args.skip_peers:
        rows += peer_rows(args.repeat)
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
