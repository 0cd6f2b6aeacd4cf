"""Scoring recordings, payload sweeps and the observer's lead / false-alarm trade-off."""

from __future__ import annotations

import csv
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from hydraulics.circuit import HydraulicParams
from observer.predictive import ObserverParams
from observer.replay import replay
from skidsteer.records.atomic import atomic_target
from skidsteer.records.recording import read_recording
from skidsteer.records.run_file import run_params_of
from skidsteer.run.params import RunParams
from skidsteer.run.scoring import (
    PRACTITIONER,
    score_arrays,
)


def score_recording(path: str | Path, **kw: float) -> dict[str, Any]:
    from skidsteer.records.run_file import decode_metadata

    rec = read_recording(path)
    if rec.observer is None:
        raise ValueError(
            f"recording {str(path)!r} has no /observer/state channel to score (a measured log: "
            "run `skidsteer observe` on it first)"
        )
    meta = decode_metadata(rec.metadata)
    params = run_params_of(meta)
    out = score_arrays(rec.boom, rec.observer, params=params, **kw)
    # A measured log (skidsteer import) has no multibody truth: its boom channel is the
    # measured dp at the observer's samples, and that is what the crossings come from.
    out["truth"] = meta.get("truth") is not False
    out["reference"] = "multibody truth dp" if out["truth"] else "the log's measured dp"
    if not out["truth"]:
        out["sensors"] = "the machine's own"  # a real log: its sensors are what they were
    return out


def _run_and_score(args: tuple[str, float, dict[str, float], int]) -> dict[str, Any]:
    from skidsteer.run.simulation import simulate

    scenario, payload, overrides, seed = args
    run = simulate(scenario, payload_kg=payload, overrides=overrides, seed=seed)
    s = score_arrays(run.boom, run.observer, params=run.params)
    return {"payload_kg": payload, "summary": run.summary(), "score": s}


def sweep(
    scenario: str,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run and score ``scenario`` at each payload; any ``concurrent.futures.Executor`` spreads
    it (default: a process pool over the local cores; a Dask client's executor works too)."""
    jobs = [(scenario, float(p), dict(overrides or {}), seed) for p in payloads_kg]
    own = executor is None
    ex = executor or ProcessPoolExecutor()
    try:
        futures = [ex.submit(_run_and_score, j) for j in jobs]
        results = []
        for i, f in enumerate(futures):
            results.append(f.result())
            if progress:
                progress(i + 1, len(futures))
    finally:
        if own:
            ex.shutdown()
    return results


def _bar(pa: float | None) -> float | None:
    """Pa as bar, rounded for a table; None (no prediction) stays None."""
    return None if pa is None else round(pa / 1e5, 2)


def sweep_rows(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for r in results:
        row: dict[str, Any] = {
            "payload_kg": r["payload_kg"],
            "true_crossings": r["score"]["true_crossings"],
            "grazes": r["score"]["observer"]["grazes"],
            "quadrant_switches": r["summary"]["quadrant_switches"],
        }
        score = r["score"]
        for name in ("observer", *PRACTITIONER):
            s = score["observer"] if name == "observer" else score["practitioner"][name]
            first = s["first_lead_s"]
            row[f"{name}_first_lead_ms"] = round(1e3 * min(first), 1) if first else None
            row[f"{name}_median_lead_ms"] = (
                round(1e3 * s["lead_median_s"], 1) if s["lead_median_s"] is not None else None
            )
            row[f"{name}_min_lead_ms"] = (
                round(1e3 * s["lead_min_s"], 1) if s["lead_min_s"] is not None else None
            )
            row[f"{name}_min_lead_clear_ms"] = (
                round(1e3 * s["lead_min_clear_s"], 1) if s["lead_min_clear_s"] is not None else None
            )
            row[f"{name}_missed"] = s["missed"]
            row[f"{name}_missed_grazes"] = s["missed_grazes"]
            row[f"{name}_false_alarms"] = s["false_alarms"]
            row[f"{name}_rms_error_bar"] = _bar(s["rms_error_pa"])
            row[f"{name}_max_error_bar"] = _bar(s["max_error_pa"])
        for name, s in score.get("rms_baselines", {}).items():
            row[f"{name}_rms_error_bar"] = _bar(s["rms_error_pa"])
        rows.append(row)
    return rows


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    with atomic_target(path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def plot_sweep(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    styles = {"observer": "o-", "dp_threshold": "s--", "dp_slope": "^:", "paper_observer": "d-."}
    presets = list(dict.fromkeys(r.get("sensors") for r in rows))
    for preset in presets:
        rs = [r for r in rows if r.get("sensors") == preset]
        p = [r["payload_kg"] for r in rs]
        tag = f" ({preset})" if preset else ""
        alpha = 1.0 if preset == presets[0] else 0.55
        for name, st in styles.items():
            first = [
                r[f"{name}_first_lead_ms"] if r[f"{name}_first_lead_ms"] is not None else np.nan
                for r in rs
            ]
            med = [
                r[f"{name}_median_lead_ms"] if r[f"{name}_median_lead_ms"] is not None else np.nan
                for r in rs
            ]
            ax[0].plot(p, first, st, alpha=alpha, label=f"{name}{tag}: first crossing")
            ax[0].plot(p, med, st, alpha=0.4 * alpha, label=f"{name}{tag}: median")
            ax[1].plot(
                p, [r[f"{name}_rms_error_bar"] for r in rs], st, alpha=alpha, label=name + tag
            )
    ax[0].set_xlabel("payload [kg]")
    ax[0].set_ylabel("lead time [ms]")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("payload [kg]")
    ax[1].set_ylabel("RMS error of dp(t + horizon) [bar]")
    ax[1].legend(fontsize=7)
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_target(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


def print_progress(done: int, total: int) -> None:
    print(f"\r  {done}/{total} runs", end="" if done < total else "\n", file=sys.stderr, flush=True)


def replay_recording(
    boom: dict[str, np.ndarray], obs_t_s: np.ndarray, params: RunParams, observer: ObserverParams
) -> dict[str, np.ndarray]:
    """Run an observer variant over a recorded run (batch form), at the control samples.

    The recording holds the sensor truth (noise off), and V_d as applied; the future inputs
    come from the recorded V_d, as the delayed reference would make them known.
    """
    t = boom["t_s"]
    idx = np.searchsorted(t, obs_t_s)
    y = np.column_stack([boom["disp_m3"][idx], boom["p_a_pa"][idx], boom["p_b_pa"][idx]])
    out = replay(params.hydraulics, observer, obs_t_s, y, boom["disp_cmd_m3"][idx])
    out["horizon_s"] = np.full(len(obs_t_s), observer.horizon_s)
    return out


def control_metrics(run: Any) -> dict[str, float]:
    """How a lowering went for the operator (issue 8 targets), from the run's arrays.

    ``p2p_mps``: peak-to-peak velocity once the (delayed) demand has been at full speed for
    0.5 s; ``tracking``: max |v - v_demand| there, as a fraction of full speed; ``lag_s``: the
    shift of the joystick demand that best matches the velocity over the lowering (the delay
    the operator feels, the reference delay included); ``t90_s``: time to 90 % of the travel.
    """
    b = run.boom
    t, u = b["t_s"], b["operator_cmd"]
    p = run.params.hydraulics
    v_full = p.pump.speed_rev_s * p.pump.displacement_max_m3 / p.cylinder.piston_area_m2
    delay = run.params.control.reference_delay_s
    v_demand = np.interp(t - delay, t, u) * v_full
    steady = (np.interp(t - delay - 0.5, t, u) <= -0.999) & (v_demand <= -0.999 * v_full)
    v = b["v_mps"]
    lowering = u < 0.0
    lags = np.arange(0.0, 1.0, 0.005)  # a shaped, gravity-bound step at 0 kg: about 0.6 s
    err = [np.mean((v - np.interp(t - tau, t, u * v_full))[lowering] ** 2) for tau in lags]
    x = b["x_m"]
    travel = x[0] - x.min()
    return {
        "quadrant_switches": run.quadrant_switches(),
        "p2p_mps": float(np.ptp(v[steady])) if steady.any() else float("nan"),
        "tracking": float(np.max(np.abs(v[steady] - v_demand[steady])) / v_full)
        if steady.any()
        else float("nan"),
        "lag_s": float(lags[int(np.argmin(err))]) if lowering.any() else float("nan"),
        "t90_s": float(t[np.argmax(x <= x[0] - 0.9 * travel)]),
        "dp_min_bar": float(b["dp_pa"].min() / 1e5),
    }


#: The uncertainty set of ``skidsteer analyze`` (the Fig. 5 band, Eq. 24): the machine's
#: operating points at these payloads, each at evenly spaced boom angles over the lift range.
UNCERTAINTY_PAYLOADS_KG = (0.0, 300.0, 840.0)
UNCERTAINTY_ANGLES = 5


def uncertainty_points(
    payloads_kg: Sequence[float] = UNCERTAINTY_PAYLOADS_KG, angles: int = UNCERTAINTY_ANGLES
) -> list[Any]:
    """The linearisation points (m_eq, F_L from the multibody machine) of the model
    uncertainty: ``angles`` boom angles over the lift range at each payload."""
    from observer.linear_model import LinearisationPoint
    from skidsteer.machine.multibody import Machine

    points = []
    for m in payloads_kg:
        mc = Machine(m)
        lo, hi = mc.lift_range_rad()
        points += [
            LinearisationPoint.from_kinematics(mc.operating_point(f), payload_kg=m)
            for f in np.linspace(lo, hi, angles)
        ]
    return points


def compare_controllers(
    scenario: Any,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    *,
    robustness: bool = False,
    progress: Callable[[int, int], None] | None = None,
    controllers: Sequence[Any] = ("baseline", "predictive"),
) -> tuple[list[dict[str, Any]], dict[float, dict[str, Any]]]:
    """Baseline against predictive control on ``scenario`` at each payload (``skidsteer
    compare``): one row of :func:`control_metrics` and energies per case, payload and
    controller; with ``robustness`` every payload over :func:`robustness_cases` (the machine
    changed, the controllers nominal). Returns the rows and the nominal runs by payload and
    controller (for the comparison plot)."""
    from skidsteer.run.simulation import run_params, simulate

    cases: list[tuple[str, dict[str, float]]] = [("nominal", {})]
    if robustness:
        cases = robustness_cases(run_params(scenario, overrides)[0].hydraulics)
    total = len(controllers) * len(payloads_kg) * len(cases)
    rows: list[dict[str, Any]] = []
    nominal_runs: dict[float, dict[str, Any]] = {}
    for case, plant in cases:
        for payload in payloads_kg:
            for ctl in controllers:
                run = simulate(
                    scenario,
                    payload_kg=payload,
                    overrides=overrides,
                    controller=ctl,
                    plant_overrides=plant,
                )
                rows.append(
                    {
                        "case": case,
                        "payload_kg": payload,
                        "controller": run.extra["controller"],
                        **control_metrics(run),
                        "energy_j": run.summary()["energy_j"],
                    }
                )
                if not plant:
                    nominal_runs.setdefault(payload, {})[run.extra["controller"]] = run
                if progress:
                    progress(len(rows), total)
    return rows, nominal_runs


def robustness_cases(h: HydraulicParams | None = None) -> list[tuple[str, dict[str, float]]]:
    """The robustness sweep around ``h`` (default: the defaults): bulk modulus +-20 %, seal friction
    +-30 %, as changes of the machine only (the observer and controller keep ``h``)."""
    if h is None:
        h = HydraulicParams()
    fr = h.friction
    out = []
    for k in (0.8, 1.0, 1.2):
        for f in (0.7, 1.0, 1.3):
            out.append(
                (
                    f"K{k:.1f} f{f:.1f}",
                    {
                        "hydraulics.bulk_modulus_pa": h.bulk_modulus_pa * k,
                        "hydraulics.friction.coulomb_n": fr.coulomb_n * f,
                        "hydraulics.friction.breakaway_n": fr.breakaway_n * f,
                        "hydraulics.friction.viscous_n_s_m": fr.viscous_n_s_m * f,
                    },
                )
            )
    return out
