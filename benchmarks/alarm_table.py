"""The alarm tables of docs/observer.md: each alarm on each reference run, per sensor preset.

    python benchmarks/alarm_table.py            # ideal (seed 0) and realistic (seeds 1-5)

For every run of ``skidsteer.studies.roc.ROC_RUNS``: true crossings, and per alarm (the observer's,
and the practitioner's threshold, slope and paper-form alarms at their default settings) the
first-crossing / median / shortest lead in ms (over clear crossings, grazes apart), missed
crossings and false alarms, summed over the seeds. Leads as observer.alarms defines them.
"""

from __future__ import annotations

import sys

import numpy as np

from skidsteer.run.batch import simulate_batch
from skidsteer.run.scoring import score_arrays
from skidsteer.run.sensors import sensor_overrides
from skidsteer.studies.roc import ROC_RUNS

ALARMS = ("observer", "paper_observer", "dp_slope", "dp_threshold")


def _ms(values: list[float], fn) -> str:
    return f"{1e3 * fn(values):.0f}" if values else "-"


def table(preset: str, seeds: list[int]) -> list[str]:
    ov = sensor_overrides(preset)
    by_run: dict[tuple[str, float], list[dict]] = {}
    for seed in seeds:
        for sc in dict.fromkeys(s for s, _ in ROC_RUNS):
            pay = [p for s, p in ROC_RUNS if s == sc]
            for p, r in zip(pay, simulate_batch(sc, pay, overrides=ov, seed=seed)):
                by_run.setdefault((sc, p), []).append(
                    score_arrays(r.boom, r.observer, params=r.params)
                )
        print(f"  {preset}: seed {seed} done", file=sys.stderr)
    head = "| run | crossings | " + " | ".join(ALARMS) + " |"
    lines = [head, "| --- | --- |" + " --- |" * len(ALARMS)]
    for (sc, p), scores in by_run.items():
        cells = []
        for name in ALARMS:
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
                    if c["first"]:
                        first.append(c["lead_s"])
                fa += a["false_alarms"]
            if not any(s["true_crossings"] for s in scores):
                cells.append(f"{fa} FA")
            else:
                cells.append(
                    f"{_ms(first, min)} / {_ms(clear, np.median)} / {_ms(clear, min)}, "
                    f"{missed} missed, {fa} FA"
                )
        n = sum(s["true_crossings"] for s in scores)
        lines.append(f"| {sc} {p:g} kg | {n} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    for preset, seeds in (("ideal", [0]), ("realistic", [1, 2, 3, 4, 5])):
        print(f"\n**{preset} sensors** (seeds {', '.join(map(str, seeds))}):\n")
        print("\n".join(table(preset, seeds)))


if __name__ == "__main__":
    main()
