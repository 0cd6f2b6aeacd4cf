"""Lead against false-alarm rate for every alarm, per sensor preset: the alarms' ROC curves.

Each alarm has one sensitivity setting (the observer's and the paper form's margin, the slope
rule's margin, the threshold's level); sweeping it traces lead against false-alarm rate. The
runs are simulated once per preset and seed (:data:`ROC_RUNS`); every alarm is a causal filter
of the recorded measured signals (:mod:`observer.alarms`), so each setting is recomputed from
the recording, not re-simulated. Leads are counted as :mod:`observer.alarms` defines them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from observer import alarms, scoring
from skidsteer.records.atomic import atomic_target
from skidsteer.run.params import RunParams
from skidsteer.run.scoring import debounce_settings, practitioner_alarms
from skidsteer.run.sensors import sensor_overrides

#: (scenario, payload kg): runs that cross (empty and light bucket, fast lowering) and runs
#: that must stay quiet (heavy payloads, slow lowering).
ROC_RUNS: tuple[tuple[str, float], ...] = (
    ("lower-fast", 0.0),
    ("lower-fast", 45.0),
    ("lower-fast", 100.0),
    ("lower-fast", 150.0),
    ("raise-lower", 0.0),
    ("raise-lower", 45.0),
    ("lower-fast", 400.0),
    ("raise-lower", 600.0),
    ("lower-slow", 0.0),
)
ALARMS = ("observer", "paper_observer", "dp_slope", "dp_threshold")
#: The swept setting of each alarm [Pa]; the default setting is among them.
SETTINGS_PA: dict[str, tuple[float, ...]] = {
    "observer": tuple(v * 1e5 for v in (-6, -4, -2, 0, 1, 2, 3, 4, 6, 8, 12)),
    "paper_observer": tuple(v * 1e5 for v in (-6, -4, -2, 0, 1, 2, 3, 4, 6, 8, 12)),
    "dp_slope": tuple(v * 1e5 for v in (-12, -8, -6, -4, -2, 0, 3, 6, 10, 15)),
    "dp_threshold": tuple(v * 1e5 for v in (1, 2, 3, 5, 7, 10, 15, 20, 30, 40, 60)),
}
SETTING_NAME = {
    "observer": "observer.alarm_margin_pa",
    "paper_observer": "margin of the paper's form",
    "dp_slope": "practitioner.slope_margin_pa",
    "dp_threshold": "practitioner.threshold_pa",
}


@dataclasses.dataclass(frozen=True)
class _Recorded:
    label: str
    duration_s: float
    t_s: np.ndarray  # control samples
    dp_meas: np.ndarray
    predictions: dict[str, np.ndarray]  # alarm -> its prediction of dp (or dp itself)
    sigma: tuple[float, float]
    truth_t: np.ndarray
    truth_dp: np.ndarray
    crossings: list[scoring.Crossing]


def _record(label: str, run: Any) -> _Recorded:
    """What the alarms need of a run: measured dp, each alarm's prediction, the truth."""
    o, params = run.observer, run.params
    dp = np.asarray(o["dp_meas_pa"], dtype=float)
    sigma_pos = float(np.max(np.where(dp >= 0.0, o["dp_pred_sigma_pa"], 0.0), initial=0.0))
    sigma_neg = float(np.max(np.where(dp < 0.0, o["dp_pred_sigma_pa"], 0.0), initial=0.0))
    predictions = {"observer": np.asarray(o["dp_pred_pa"], dtype=float)}
    for name, (pred, _, _) in practitioner_alarms(run.boom, o, params).items():
        predictions[name] = pred
    return _Recorded(
        label,
        float(run.scenario.duration_s),
        np.asarray(o["t_s"], dtype=float),
        dp,
        predictions,
        (sigma_pos, sigma_neg),
        run.boom["t_s"],
        run.boom["dp_pa"],
        scoring.true_crossings(run.boom["t_s"], run.boom["dp_pa"]),
    )


def _alarm(name: str, setting_pa: float, rec: _Recorded, params: RunParams) -> np.ndarray:
    op = params.observer
    debounce = debounce_settings(op)
    pred = rec.predictions[name]
    if name == "observer":  # margins below 0 too: the ROC goes past the parameter's range
        return alarms.debounced_alarm(
            rec.dp_meas,
            pred,
            margin_pa=setting_pa,
            z=op.alarm_noise_z,
            sigma_pa=rec.sigma,
            **debounce,
        )
    if name == "paper_observer":  # the plain alarm: no hold, no hysteresis, no noise term
        return alarms.debounced_alarm(
            rec.dp_meas,
            pred,
            margin_pa=setting_pa,
            arm_pa=op.alarm_arm_pa,
            release_pa=0.0,
            hold_s=0.0,
            sample_time_s=op.sample_time_s,
        )
    return alarms.debounced_alarm(rec.dp_meas, pred, margin_pa=setting_pa, **debounce)


def roc_table(
    presets: Sequence[str] = ("ideal", "realistic"),
    seeds: Sequence[int] = (1, 2, 3),
    overrides: dict[str, float] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """One row per (preset, alarm, setting): false alarms per minute over all runs, the
    median, shortest and shortest first-crossing lead (a missed crossing a lead of 0), and
    the missed crossings (grazes apart: they cannot be alarmed, see observer.scoring).
    The ideal preset is noise-free, so it runs one seed."""
    from skidsteer.run.batch import simulate_batch

    by_scenario: dict[str, list[float]] = {}
    for sc, p in ROC_RUNS:
        by_scenario.setdefault(sc, []).append(p)
    jobs = [
        (preset, seed) for preset in presets for seed in (seeds[:1] if preset == "ideal" else seeds)
    ]
    rows: list[dict[str, Any]] = []
    done = 0
    for preset in presets:
        ov = {**sensor_overrides(preset), **(overrides or {})}
        recorded: list[_Recorded] = []
        params = RunParams().with_overrides(ov)
        for _, seed in [j for j in jobs if j[0] == preset]:
            for sc, payloads in by_scenario.items():
                runs = simulate_batch(sc, payloads, overrides=ov, seed=seed)
                recorded += [_record(f"{sc} {p:g} kg", r) for p, r in zip(payloads, runs)]
            done += 1
            if progress:
                progress(done, len(jobs))
        minutes = sum(r.duration_s for r in recorded) / 60.0
        horizon = params.observer.horizon_s
        for name in ALARMS:
            for setting in SETTINGS_PA[name]:
                leads, firsts, missed, false = [], [], 0, 0
                for rec in recorded:
                    s = scoring.score(
                        rec.truth_t,
                        rec.truth_dp,
                        rec.t_s,
                        rec.predictions[name],
                        _alarm(name, setting, rec, params),
                        horizon,
                        crossings=rec.crossings,
                    )
                    false += s["false_alarms"]
                    missed += s["missed"] - s["missed_grazes"]
                    for c in s["crossings"]:
                        if c["graze"]:
                            continue
                        # a missed crossing is a lead of 0: an alarm that catches few
                        # crossings cannot show a long median lead
                        leads.append(c["lead_s"] or 0.0)
                        if c["first"]:
                            firsts.append(c["lead_s"] or 0.0)
                rows.append(
                    {
                        "sensors": preset,
                        "alarm": name,
                        "setting": SETTING_NAME[name],
                        "setting_bar": round(setting / 1e5, 3),
                        "false_alarms_per_min": round(false / minutes, 3),
                        "lead_median_ms": _ms(np.median(leads) if leads else None),
                        "lead_min_ms": _ms(min(leads) if leads else None),
                        "first_lead_min_ms": _ms(min(firsts) if firsts else None),
                        "missed": missed,
                    }
                )
    return rows


def _ms(value: Any) -> float | None:
    return None if value is None else round(1e3 * float(value), 1)


def plot_roc(rows: list[dict[str, Any]], path: Path) -> None:
    """Median lead against the false-alarm rate, one curve per alarm (its setting swept),
    one panel per sensor preset."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(dict.fromkeys(r["sensors"] for r in rows))
    fig, axes = plt.subplots(1, len(presets), figsize=(6.0 * len(presets), 4.4), squeeze=False)
    style = {"observer": "o-", "paper_observer": "d-", "dp_slope": "^-", "dp_threshold": "s-"}
    floor = 1.0  # a rate of 0 is drawn here (log axis)
    for ax, preset in zip(axes[0], presets):
        for name in ALARMS:
            rs = sorted(
                (r for r in rows if r["sensors"] == preset and r["alarm"] == name),
                key=lambda r: (r["false_alarms_per_min"], r["setting_bar"]),
            )
            fa = [max(r["false_alarms_per_min"], floor) for r in rs]
            med = [np.nan if r["lead_median_ms"] is None else r["lead_median_ms"] for r in rs]
            ax.plot(fa, med, style[name], ms=4, label=name)
        ax.set_xscale("log")
        ax.set_xlabel(f"false alarms per minute, all runs (0 drawn at {floor:g})")
        ax.set_ylabel("median lead [ms] (a missed crossing counts 0)")
        ax.set_title(f"sensors: {preset}")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8, loc="center right")
    fig.suptitle("Alarm ROC: " + ", ".join(f"{sc} {p:g} kg" for sc, p in ROC_RUNS), fontsize=8)
    fig.tight_layout()
    with atomic_target(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
