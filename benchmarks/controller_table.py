"""Practitioners' feedback controllers against the baseline and the predictive controller
(docs/controllers.md): does feedback alone remove the pump mode oscillation?

    python benchmarks/controller_table.py [--payload-kg 0,160] [--seed 1] [--json FILE]

Each operator scenario and lower-fast, per payload, realistic sensors, one seed, every run with
``simulate()`` (top-stop-lower reaches a stop, where a batch may round differently). Per run:
III<->IV switches, the steady velocity swing (peak-to-peak once the delayed demand has been at
full speed for 0.5 s; - where it never is), tracking (max |v - v_d| there, of full speed), the
lag (the best shift of the joystick demand), the lowest dp, the pump shaft's net energy and
what it pumped in quadrant III. Ends with one line per controller: runs without a switch,
runs with at most one, and the most switches.
"""

from __future__ import annotations

import argparse
import json
import math

from skidsteer.run.practitioners import CrossPortLeak, DpSlope, PressurePI
from skidsteer.run.scenarios import OPERATOR_SCENARIOS
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import simulate
from skidsteer.studies.evaluation import control_metrics

SCENARIOS = (*OPERATOR_SCENARIOS, "lower-fast")
CONTROLLERS = ("baseline", CrossPortLeak, PressurePI, DpSlope, "predictive")


def rows(payloads: list[float], seed: int) -> list[dict]:
    out = []
    for sc in SCENARIOS:
        for p in payloads:
            for c in CONTROLLERS:
                run = simulate(
                    sc,
                    p,
                    sensor_overrides("realistic"),
                    seed=seed,
                    controller=c if isinstance(c, str) else c(),
                )
                e = run.summary()["energy_j"]
                out.append(
                    {
                        "scenario": sc,
                        "payload_kg": p,
                        "controller": run.extra["controller"],
                        **control_metrics(run),
                        "shaft_net_kj": e["pump_shaft_net_j"] / 1e3,
                        "pumped_iii_kj": e["pump_shaft_quadrant_III_j"] / 1e3,
                    }
                )
    return out


def _cell(v: float, fmt: str) -> str:
    return "-" if isinstance(v, float) and math.isnan(v) else format(v, fmt)


def table(result: list[dict]) -> str:
    head = (
        "| run | controller | switches | v swing m/s | tracking | lag ms | dp min bar "
        "| shaft net kJ | pumped in III kJ |\n| --- | --- | --- | --- | --- | --- | --- | --- "
        "| --- |\n"
    )
    lines = []
    for r in result:
        lines.append(
            f"| {r['scenario']} {r['payload_kg']:g} kg | {r['controller']} "
            f"| {r['quadrant_switches']} | {_cell(r['p2p_mps'], '.3f')} "
            f"| {_cell(100 * r['tracking'], '.0f')} % | {1e3 * r['lag_s']:.0f} "
            f"| {r['dp_min_bar']:.1f} | {r['shaft_net_kj']:.2f} | {r['pumped_iii_kj']:.2f} |"
        )
    return head + "\n".join(lines).replace("| - % |", "| - |")


def verdicts(result: list[dict]) -> str:
    out = []
    for name in dict.fromkeys(r["controller"] for r in result):
        mine = [r for r in result if r["controller"] == name]
        sw = [r["quadrant_switches"] for r in mine]
        out.append(
            f"{name}: {sum(s == 0 for s in sw)} of {len(sw)} runs without a switch, "
            f"{sum(s <= 1 for s in sw)} with at most one, most {max(sw)}; "
            f"lowest dp {min(r['dp_min_bar'] for r in mine):.1f} bar"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payload-kg", default="0,160")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    result = rows([float(v) for v in args.payload_kg.split(",")], args.seed)
    print(table(result))
    print()
    print(verdicts(result))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
