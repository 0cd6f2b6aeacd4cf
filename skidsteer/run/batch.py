"""Many runs at once: :func:`~skidsteer.run.simulation.simulate` for a list of payloads (and
seeds, plants, scenarios), as fleets of machines in one MuJoCo model each.

:func:`simulate_batch` hands the machines to the one run loop
(:func:`skidsteer.run.simulation.simulate_machines`), cut into fleets run side by side on threads
(the stepping and the compiled control sample release the GIL), or, with ``executor``, into chunks
spread over processes (or a Dask cluster). Each run is the one ``simulate()`` returns, bit for
bit, except while a machine sits on an end stop
(:class:`~skidsteer.run.simulation.BatchEndStopWarning`). :func:`sweep` runs and scores a payload
sweep this way.
"""

from __future__ import annotations

import contextlib
import dataclasses
import numbers
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from typing import Any

from skidsteer.run.params import RunParams
from skidsteer.run.scenarios import Scenario, resolve
from skidsteer.run.simulation import BatchEndStopWarning, Run, run_params, simulate_machines

__all__ = [
    "BatchEndStopWarning",
    "default_threads",
    "run_and_score",
    "simulate_batch",
    "sweep",
]


# One dict of hydraulics.* overrides for every machine, or one per machine.
PlantOverrides = Mapping[str, float] | Sequence[Mapping[str, float] | None] | None


def _per_machine_plants(plant_overrides: PlantOverrides, n: int) -> list[dict[str, float]]:
    if plant_overrides is None or isinstance(plant_overrides, Mapping):
        return [dict(plant_overrides or {})] * n
    plants = [dict(po or {}) for po in plant_overrides]
    if len(plants) != n:
        raise ValueError(f"got {len(plants)} plant_overrides for {n} payloads")
    return plants


def _per_machine_scenarios(
    scenario: Scenario | str | Sequence[Scenario | str], n: int, controller: str | Any
) -> list[Scenario]:
    """One Scenario per machine (``controller`` replacing theirs); a batch shares the
    duration, the start, the controller and the overrides (one observer design, one clock)."""
    if isinstance(scenario, str | Scenario):
        one = resolve(scenario) if isinstance(scenario, str) else scenario
        scenarios = [one] * n
    else:
        scenarios = [resolve(s) if isinstance(s, str) else s for s in scenario]
        if len(scenarios) != n:
            raise ValueError(f"got {len(scenarios)} scenarios for {n} payloads")
    if controller is not None:
        scenarios = [dataclasses.replace(s, controller=controller) for s in scenarios]
    first = scenarios[0]
    for s in scenarios[1:]:
        for name in ("duration_s", "start_fraction", "controller", "overrides"):
            if getattr(s, name) != getattr(first, name):
                raise ValueError(
                    f"scenario {s.name!r}: {name}={getattr(s, name)!r} differs from "
                    f"{first.name!r}'s {getattr(first, name)!r}; the scenarios of a batch "
                    "share duration_s, start_fraction, controller and overrides"
                )
    return scenarios


# Below this a thread's fleet set-up outweighs what it gains (lower-fast on two threads:
# 4 machines 0.9 x, 8 machines 1.4 x, 16 1.7 x the one-thread batch).
MIN_MACHINES_PER_THREAD = 4


def default_threads(n_machines: int) -> int:
    """Threads :func:`simulate_batch` uses for ``n_machines``: one per CPU, each with at least
    ``MIN_MACHINES_PER_THREAD`` machines."""
    return max(1, min(os.cpu_count() or 1, n_machines // MIN_MACHINES_PER_THREAD))


def _split(n: int, parts: int) -> list[range]:
    parts = max(1, min(parts, n))
    edges = [round(i * n / parts) for i in range(parts + 1)]
    return [range(a, b) for a, b in zip(edges, edges[1:]) if b > a]


def simulate_batch(
    scenario: Scenario | str | Sequence[Scenario | str],
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int | Sequence[int] = 0,
    params: RunParams | None = None,
    controller: str | Any = None,
    *,
    executor: Executor | None = None,
    chunks: int | None = None,
    plant_overrides: PlantOverrides = None,
    threads: int | None = None,
) -> list[Run]:
    """:func:`~skidsteer.run.simulation.simulate` of ``scenario`` at every payload, all at once.

    Returns one :class:`~skidsteer.run.simulation.Run` per payload, in order, equal to what
    ``simulate(scenario, payload_kg=p, overrides=..., seed=s, params=..., controller=...,
    plant_overrides=...)`` returns (see the module docstring); ``seed`` is one seed for all or
    one per payload, ``plant_overrides`` (``hydraulics.*``: the machine, not the observer or
    the controller) one dict for all or one per payload (Monte-Carlo over the plant);
    ``scenario`` one for all or one per payload (commands: each machine its own joystick
    profile; they must share duration, start, controller and overrides).
    ``wall_s`` of each run is its share of the batch loop. With ``executor`` the payloads are
    cut into ``chunks`` (default 2) contiguous batches, each run in one task (results in
    order). Without one, the machines are cut into ``threads`` fleets run side by side on
    threads (MuJoCo, the compiled callbacks and the compiled control sample release the GIL;
    default: one per CPU, at least 4 machines each, see :func:`default_threads`; one with
    ``simulation.native=0``, whose Python callbacks stop MuJoCo compiling models on other
    threads). The results do not depend on either. ``controller`` may be a controller of the
    interface (:mod:`skidsteer.run.controller`): each fleet gets its own copy.
    """
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, int) or threads < 1
    ):
        raise ValueError(f"threads={threads!r} must be a positive integer")
    payloads = [float(p) for p in payloads_kg]
    if not payloads:
        return []
    seeds = [seed] * len(payloads) if isinstance(seed, numbers.Integral) else list(seed)
    if len(seeds) != len(payloads):
        raise ValueError(f"got {len(seeds)} seeds for {len(payloads)} payloads")
    plants = _per_machine_plants(plant_overrides, len(payloads))
    scenarios = _per_machine_scenarios(scenario, len(payloads), controller)
    rp, _ = run_params(scenarios[0], overrides, params)
    if not rp.simulation.native:
        # MuJoCo refuses to compile while Python act callbacks run: one thread at a time.
        if threads is not None and threads > 1:
            raise ValueError(
                f"threads={threads!r} needs the compiled callbacks (simulation.native=1); "
                "with simulation.native=0 the batch runs on one thread"
            )
        threads = 1
    n_threads = default_threads(len(payloads)) if threads is None else threads
    if executor is None and n_threads == 1:
        return simulate_machines(scenarios, payloads, overrides, seeds, params, plants)
    with contextlib.ExitStack() as stack:
        if executor is None:  # parts of the fleet side by side on threads
            executor = stack.enter_context(ThreadPoolExecutor(n_threads))
            chunks = n_threads
        futures = [
            executor.submit(
                simulate_batch,
                [scenarios[i] for i in part],
                [payloads[i] for i in part],
                overrides,
                [seeds[i] for i in part],
                params,
                plant_overrides=[plants[i] for i in part],
                threads=1,
            )
            for part in _split(len(payloads), chunks or 2)
        ]
        return [run for f in futures for run in f.result()]


def run_and_score(
    scenario: Scenario | str,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    controller: str | None = None,
    plant_overrides: dict[str, float] | None = None,
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """``skidsteer.studies.evaluation``'s run-and-score job for a chunk of payloads, as one
    batch."""
    from skidsteer.run.scoring import score_arrays

    runs = simulate_batch(
        scenario,
        payloads_kg,
        overrides,
        seed,
        controller=controller,
        plant_overrides=plant_overrides,
        threads=threads,
    )
    return [
        {
            "payload_kg": float(p),
            "summary": r.summary(),
            "score": score_arrays(r.boom, r.observer, params=r.params),
        }
        for p, r in zip(payloads_kg, runs)
    ]


def sweep(
    scenario: str,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
    chunks: int | None = None,
    controller: str | None = None,
    plant_overrides: dict[str, float] | None = None,
) -> list[dict[str, Any]]:
    """:func:`skidsteer.studies.evaluation.sweep` with the runs batched: the same results (the runs
    are the single runs, bit for bit), ``chunks`` batches (default: 1 without an executor, 2
    with one) spread over ``executor`` (a process pool, a Dask client's executor, ...);
    ``controller`` replaces the scenario's (``baseline`` or ``predictive``);
    ``plant_overrides`` change the machines only (the observer keeps the nominal model)."""
    payloads = [float(p) for p in payloads_kg]
    parts = _split(len(payloads), chunks or (2 if executor is not None else 1))
    plant = dict(plant_overrides or {})
    jobs = [
        ([payloads[i] for i in part], dict(overrides or {}), seed, controller, plant)
        for part in parts
    ]
    results: list[dict[str, Any]] = []
    if executor is None:
        for chunk, ov, sd, ctl, pl in jobs:
            results.extend(run_and_score(scenario, chunk, ov, sd, ctl, pl))
            if progress:
                progress(len(results), len(payloads))
        return results
    # One thread per task: the executor's workers are the parallelism.
    futures = [executor.submit(run_and_score, scenario, *job, 1) for job in jobs]
    for f in futures:
        results.extend(f.result())
        if progress:
            progress(len(results), len(payloads))
    return results
