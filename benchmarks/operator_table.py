"""The operator tables of docs/observer.md and docs/control.md: each operator scenario
(skidsteer.run.scenarios.OPERATOR_SCENARIOS) per payload class, realistic sensors, seeds 1-3.

    python benchmarks/operator_table.py [--payload-kg 0,160,400] [--seeds 1,2,3]
                                        [--set NAME=VALUE ...] [--json FILE]

Alarms (baseline controller): per alarm (the observer's, the practitioner's threshold, slope
and paper-form alarms) the shortest first-crossing lead, the every-crossing lead's minimum,
10th percentile and median over clear crossings (grazes apart), and missed crossings and false
alarms per 10 s of running; leads as observer.scoring defines them. The predictive
controller: III/IV switches (most over the seeds), tracking error (fraction of full speed,
steady full-speed lowering; - where the demand never holds full speed for 0.5 s), lag, 90 %
lowering time against the baseline's, the lowest dp. Every run with ``simulate()`` (one run
at a time: top-stop-lower reaches a stop, where a batch may round differently).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from skidsteer.run.scenarios import OPERATOR_SCENARIOS
from skidsteer.run.scoring import score_arrays
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import simulate
from skidsteer.studies.evaluation import control_metrics

ALARMS = ("observer", "paper_observer", "dp_slope", "dp_threshold")


def _ms(values: list[float], fn) -> str:
    return f"{1e3 * fn(values):.0f}" if values else "-"


def _alarm_cell(scores: list[dict], name: str, seconds: float) -> dict:
    first, clear, missed, fa = [], [], 0, 0
    for s in scores:
        a = s["observer"] if name == "observer" else s["practitioner"][name]
        for c in a["crossings"]:
            if c["graze"]:
                continue
            if c["lead_s"] is None:
                missed += 1
                continue
            clear.append(c["lead_s"])
        firsts = [c for c in a["crossings"] if c["first"] and not c["graze"]]
        first += [c["lead_s"] if c["lead_s"] is not None else float("nan") for c in firsts]
        fa += a["false_alarms"]
    first_ok = [v for v in first if v == v]
    return {
        "first_min_ms": _ms(first_ok, min),
        "first_missed": len(first) - len(first_ok),
        "min_ms": _ms(clear, min),
        "p10_ms": _ms(clear, lambda v: np.percentile(v, 10)),
        "median_ms": _ms(clear, np.median),
        "missed_per_10s": round(10.0 * missed / seconds, 2),
        "false_per_10s": round(10.0 * fa / seconds, 2),
    }


def measure(payloads: list[float], seeds: list[int], overrides: dict[str, float]) -> list[dict]:
    ov = {**sensor_overrides("realistic"), **overrides}
    rows = []
    for sc in OPERATOR_SCENARIOS:
        for p in payloads:
            scores, base_m, pred_m, seconds, crossings, grazes = [], [], [], 0.0, 0, 0
            for seed in seeds:
                base = simulate(sc, p, overrides=ov, seed=seed)
                pred = simulate(sc, p, overrides=ov, seed=seed, controller="predictive")
                s = score_arrays(base.boom, base.observer, params=base.params)
                scores.append(s)
                seconds += float(base.scenario.duration_s)
                crossings += s["true_crossings"]
                grazes += s["observer"]["grazes"]
                base_m.append(control_metrics(base))
                pred_m.append(control_metrics(pred))
            tracking = [m["tracking"] for m in pred_m if m["tracking"] == m["tracking"]]
            rows.append(
                {
                    "scenario": sc,
                    "payload_kg": p,
                    "crossings": crossings,
                    "grazes": grazes,
                    "alarms": {a: _alarm_cell(scores, a, seconds) for a in ALARMS},
                    "baseline_switches_max": max(m["quadrant_switches"] for m in base_m),
                    "switches_max": max(m["quadrant_switches"] for m in pred_m),
                    "tracking_max": round(max(tracking), 3) if tracking else None,
                    "lag_ms": [round(1e3 * m["lag_s"]) for m in pred_m],
                    "baseline_lag_ms": [round(1e3 * m["lag_s"]) for m in base_m],
                    "t90_ratio": round(
                        float(np.median([a["t90_s"] / b["t90_s"] for a, b in zip(pred_m, base_m)])),
                        3,
                    ),
                    "dp_min_bar": round(min(m["dp_min_bar"] for m in pred_m), 1),
                    "baseline_dp_min_bar": round(min(m["dp_min_bar"] for m in base_m), 1),
                }
            )
            print(f"  {sc} {p:g} kg done", file=sys.stderr)
    return rows


def alarm_table(rows: list[dict]) -> list[str]:
    head = "| run | crossings (grazes) | " + " | ".join(ALARMS) + " |"
    out = [head, "| --- | --- |" + " --- |" * len(ALARMS)]
    for r in rows:
        cells = []
        for a in ALARMS:
            c = r["alarms"][a]
            first = c["first_min_ms"] + (
                f" ({c['first_missed']} missed)" if c["first_missed"] else ""
            )
            cells.append(
                f"{first}; {c['min_ms']} / {c['p10_ms']} / {c['median_ms']}; "
                f"{c['missed_per_10s']:g} M, {c['false_per_10s']:g} FA"
            )
        out.append(
            f"| {r['scenario']} {r['payload_kg']:g} kg | {r['crossings']} ({r['grazes']}) | "
            + " | ".join(cells)
            + " |"
        )
    return out


def control_table(rows: list[dict]) -> list[str]:
    out = [
        "| run | switches: baseline / predictive | tracking | lag ms (seeds) | t90 / baseline "
        "| dp min bar: baseline / predictive |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        track = "-" if r["tracking_max"] is None else f"{100 * r['tracking_max']:.0f} %"
        out.append(
            f"| {r['scenario']} {r['payload_kg']:g} kg | {r['baseline_switches_max']} / "
            f"{r['switches_max']} | {track} | {', '.join(map(str, r['lag_ms']))} | "
            f"{r['t90_ratio']:.2f} | {r['baseline_dp_min_bar']:g} / {r['dp_min_bar']:g} |"
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payload-kg", default="0,160,400")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--json", help="also write the rows as JSON here")
    args = ap.parse_args()
    overrides = {}
    for item in args.set:
        name, _, value = item.partition("=")
        overrides[name] = float(value)
    rows = measure(
        [float(v) for v in args.payload_kg.split(",")],
        [int(v) for v in args.seeds.split(",")],
        overrides,
    )
    print(
        "\n**Alarms** (baseline controller; first-crossing lead min; every clear crossing's "
        "lead min / 10th percentile / median, ms; missed crossings and false alarms per 10 s):\n"
    )
    print("\n".join(alarm_table(rows)))
    print("\n**Predictive controller** (most switches over the seeds):\n")
    print("\n".join(control_table(rows)))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
