"""Commands for studies over many runs: ``compare``, ``tradeoff``, ``sweep``, ``map``, ``paper``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from skidsteer.cli.common import (
    CTL,
    UsageError,
    _check_output,
    _check_run_size,
    _controller,
    _controller_arg,
    _json_text,
    _naming,
    _number_list,
    _payload_range,
    _plant_overrides,
    _plant_set_arg,
    _progress,
    _scenario,
    _seed,
    _sensors_arg,
    _whole,
    _with_sensors,
    parse_overrides,
)


def cmd_sweep(args: argparse.Namespace) -> int:
    from skidsteer.run.batch import sweep
    from skidsteer.run.sensors import sensor_overrides
    from skidsteer.studies.evaluation import plot_sweep, sweep_rows, write_csv

    overrides, ramp = parse_overrides(args.set or [])
    presets = args.sensors or [None]
    for preset in args.sensors or []:
        try:
            sensor_overrides(preset)
        except ValueError as exc:
            raise UsageError(f"--sensors: {exc}") from None
    if ramp is not None:
        raise UsageError("sweep takes no scenario.ramp_s; write a TOML scenario instead")
    plant_overrides = _plant_overrides(args.plant_set)
    sc = _scenario(args.scenario)
    n = len(args.payload_kg)
    _check_run_size(sc, overrides, args.allow_large, n * len(presets), n, recorded=0)
    out = Path(args.out) if args.out else Path("recordings") / f"sweep_{Path(args.scenario).stem}"
    if not args.out:
        out.parent.mkdir(parents=True, exist_ok=True)  # the default place, as `run` makes it
    _check_output(out, "--out", written=[out.with_suffix(".csv"), out.with_suffix(".png")])
    rows = []
    for preset in presets:
        label = f", sensors {preset}" if preset else ""
        print(f"sweep {args.scenario}: {len(args.payload_kg)} payloads{label}", file=sys.stderr)
        results = sweep(
            args.scenario,
            args.payload_kg,
            {**sensor_overrides(preset), **overrides} if preset else overrides,
            seed=args.seed,
            progress=_progress,
            controller=args.controller,
            plant_overrides=plant_overrides,
        )
        rows += [{"sensors": preset, **r} if preset else r for r in sweep_rows(results)]
    with _naming(out.with_suffix(".csv")):
        write_csv(rows, out.with_suffix(".csv"))
    with _naming(out.with_suffix(".png")):
        plot_sweep(rows, out.with_suffix(".png"), f"{args.scenario}: lead time and error")
    if args.json:
        print(_json_text(rows, indent=2))
        return 0
    names = ("observer", "dp_threshold", "dp_slope", "paper_observer")
    prev = None
    print(
        f"{'payload':>8} {'cross':>5} | "
        + " | ".join(f"{n + ': first/med/min ms, miss, FA':<34}" for n in names)
    )
    for r in rows:
        if r.get("sensors") not in (None, prev):
            print(f"sensors: {r['sensors']}")
        prev = r.get("sensors")
        cells = [
            f"{r[n + '_first_lead_ms'] or '-'}/{r[n + '_median_lead_ms'] or '-'}"
            f"/{r[n + '_min_lead_ms'] or '-'}, {r[n + '_missed']}, {r[n + '_false_alarms']}"
            for n in names
        ]
        print(
            f"{r['payload_kg']:8.0f} {r['true_crossings']:5d} | "
            + " | ".join(f"{c:<34}" for c in cells)
        )
    print(f"wrote {out.with_suffix('.csv')} and {out.with_suffix('.png')}")
    return 0


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:g}"


def cmd_tradeoff(args: argparse.Namespace) -> int:
    from skidsteer.run.sensors import sensor_overrides
    from skidsteer.studies.evaluation import write_csv
    from skidsteer.studies.roc import plot_roc, roc_table

    overrides, _ = parse_overrides(args.set or [])
    for preset in args.sensors:
        try:
            sensor_overrides(preset)
        except ValueError as exc:
            raise UsageError(f"--sensors: {exc}") from None
    seeds = [int(v) for v in args.seeds]
    if any(v != w for v, w in zip(seeds, args.seeds)):
        raise UsageError(f"--seeds {args.seeds}: whole numbers")
    if len(set(seeds)) != len(seeds):  # a repeated seed repeats a run and inflates the counts
        raise UsageError(f"--seeds {','.join(map(str, seeds))}: each seed at most once")
    out = Path(args.out)
    if args.out == DEFAULT_TRADEOFF_OUT:
        out.parent.mkdir(parents=True, exist_ok=True)  # the default place, as `run` makes it
    _check_output(out, "--out", written=[out.with_suffix(".csv"), out.with_suffix(".png")])
    print("simulating the reference runs per sensor preset and seed", file=sys.stderr)
    rows = roc_table(args.sensors, seeds, overrides, progress=_progress)
    with _naming(out.with_suffix(".csv")):
        write_csv(rows, out.with_suffix(".csv"))
    with _naming(out.with_suffix(".png")):
        plot_roc(rows, out.with_suffix(".png"))
    if args.json:
        print(_json_text(rows, indent=2))
        return 0
    print(
        f"{'sensors':<10} {'alarm':<15} {'setting':>8} {'FA/min':>7} {'median':>7} "
        f"{'min':>6} {'first min':>9} {'missed':>6}"
    )
    for r in rows:
        print(
            f"{r['sensors']:<10} {r['alarm']:<15} {r['setting_bar']:6.1f}bar "
            f"{r['false_alarms_per_min']:7.2f} {_cell(r['lead_median_ms']):>7} "
            f"{_cell(r['lead_min_ms']):>6} {_cell(r['first_lead_min_ms']):>9} {r['missed']:>6}"
        )
    print(f"wrote {out.with_suffix('.csv')} and {out.with_suffix('.png')}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from skidsteer.run.simulation import simulate

    overrides, ramp = parse_overrides(args.set or [])
    overrides = _with_sensors(args, overrides)
    sc = _scenario(args.scenario, ramp)
    from skidsteer.studies.evaluation import compare_controllers, robustness_cases

    ctls = (*CTL, *(args.controller or []))
    runs = len(args.payload_kg) * len(ctls) * (len(robustness_cases()) if args.robustness else 1)
    _check_run_size(sc, overrides, args.allow_large, runs, runs, recorded=0)
    if args.plot is not None:
        _check_output(Path(args.plot), "--plot", ".png")

    try:
        rows, nominal_runs = compare_controllers(
            sc,
            args.payload_kg,
            overrides,
            robustness=args.robustness,
            progress=_progress,
            controllers=ctls,
        )
    except ValueError as exc:  # a controller of the interface that failed, a physics failure
        raise UsageError(str(exc)) from None
    if args.plot is not None:
        from skidsteer.views.plotting import plot_control_comparison

        if not nominal_runs:  # the robustness cases hold the nominal machine as "K1.0 f1.0"
            nominal_runs = {
                p: {c: simulate(sc, payload_kg=p, overrides=overrides, controller=c) for c in CTL}
                for p in args.payload_kg
            }
        with _naming(Path(args.plot)):
            plot_control_comparison(nominal_runs, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.json:
        print(_json_text(rows, indent=2))
        return 0
    print(
        f"{'case':<15} {'kg':>5} {'controller':<11} {'switches':>8} {'v p2p m/s':>9} "
        f"{'track %':>7} {'lag s':>6} {'t90 s':>6} {'dp min bar':>10} {'III pump kJ':>11} "
        f"{'recov. kJ':>9}"
    )
    for r in rows:
        e = r["energy_j"]
        print(
            f"{r['case']:<15} {r['payload_kg']:5.0f} {r['controller']:<11} "
            f"{r['quadrant_switches']:8d} {r['p2p_mps']:9.3f} {100 * r['tracking']:7.1f} "
            f"{r['lag_s']:6.3f} {r['t90_s']:6.2f} {r['dp_min_bar']:10.1f} "
            f"{e['pump_shaft_quadrant_III_j'] / 1e3:11.2f} {e['recovered_motoring_j'] / 1e3:9.2f}"
        )
    if any(math.isnan(r["lag_s"]) for r in rows):
        print("(nan: the scenario has no lowering; the figures are about lowering)")
    if args.robustness:
        pred = [r for r in rows if r["controller"] == "predictive"]
        base = {(r["case"], r["payload_kg"]): r for r in rows if r["controller"] == "baseline"}
        ratios = [
            r["p2p_mps"] / base[(r["case"], r["payload_kg"])]["p2p_mps"]
            for r in pred
            if base[(r["case"], r["payload_kg"])]["quadrant_switches"] >= 3
        ]
        print(
            f"predictive, worst of {len(pred)}: "
            f"switches {max(r['quadrant_switches'] for r in pred)}"
            f", lag {max(r['lag_s'] for r in pred):.3f} s"
            f", tracking {100 * max(r['tracking'] for r in pred):.1f} %"
            f", p2p / baseline {max(ratios, default=float('nan')):.3f} (where it oscillates)"
            f", dp min {min(r['dp_min_bar'] for r in pred):.1f} bar"
        )
    return 0


DEFAULT_TRADEOFF_OUT = "recordings/tradeoff"


def cmd_map(args: argparse.Namespace) -> int:
    from skidsteer.studies import design_map as dm

    overrides, ramp = parse_overrides(args.set or [])
    sc = _scenario(args.scenario, ramp)
    try:
        spec = dm.MapSpec(
            sc,
            tuple(args.payload_kg),
            tuple(dm.parse_grid(args.speed, "--speed")),
            tuple(dm.parse_vary(v) for v in args.vary or []),
            CTL if args.controller == "both" else (args.controller,),
            overrides,
            args.seed,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    panels = sum(len(values) for _, values in spec.vary) or 1
    if panels > dm.MAX_PANELS:
        raise UsageError(
            f"--vary: {panels} panels; at most {dm.MAX_PANELS} (a figure of more is unreadable: "
            "split the values over several maps, each its own table)"
        )
    per_speed = len(spec.payloads_kg)  # one batch: a speed's payloads
    cells = per_speed * len(spec.speeds) * panels * len(spec.controllers)
    _check_run_size(sc, overrides, args.allow_large, cells, per_speed, recorded=0)
    out = Path(args.out) if args.out else Path("recordings") / f"map_{Path(args.scenario).stem}"
    if not args.out:
        out.parent.mkdir(parents=True, exist_ok=True)  # the default place, as `run` makes it
    try:
        paths = dm.map_paths(out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    _check_output(out, "--out", written=paths)
    try:
        with dm.open_executor(args.executor, args.workers) as executor:
            print(f"map {sc.name}: {len(spec.cells())} cells, table {paths[0]}", file=sys.stderr)
            result = dm.run_map(spec, paths[0], executor, _progress)
    except (ValueError, KeyError) as exc:  # a foreign or damaged table, an unknown executor
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    bounds = dm.write_map(result, out)
    if args.json:
        print(_json_text({"skipped": result.skipped, "boundary": bounds}, indent=2))
        return 0
    if result.skipped:
        print(f"{result.skipped} cells from the table, {result.ran} run", file=sys.stderr)
    for panel in spec.panels():
        for ctl in spec.controllers:
            rows = [b for b in bounds if b["panel"] == panel.label and b["controller"] == ctl]
            top = max(spec.payloads_kg)
            stops = ", ".join(
                f"{b['speed']:g}: "
                + (
                    "-"
                    if not b["oscillating_cells"]
                    else f"{b['boundary_kg']:g} kg"
                    if math.isfinite(b["boundary_kg"])
                    else f"> {top:g} kg"
                )
                for b in rows
            )
            n = sum(b["oscillating_cells"] for b in rows)
            print(
                f"{panel.label:<36} {ctl:<10} {n:4d}/{len(spec.payloads_kg) * len(rows)} "
                f"oscillate; stops at (speed: payload) {stops}"
            )
    print(f"wrote {paths[0]}, {paths[1]} and {paths[2]}")
    return 0


def _add_map_parser(sub: Any) -> None:
    s = sub.add_parser("map", help="where pump mode oscillation happens: payload x speed x design")
    s.add_argument("scenario", nargs="?", default="lower-fast", help="built-in name or FILE.toml")
    s.add_argument(
        "--payload-kg",
        type=_payload_range,
        default="0:840:20",
        help="START:STOP:STEP or a comma list (default 0:840:20)",
    )
    s.add_argument(
        "--speed",
        default="0.2:1:0.1",
        help="fractions of the scenario's joystick command, 0.01 to 1: START:STOP:STEP or a "
        "comma list",
    )
    s.add_argument(
        "--vary",
        action="append",
        metavar="NAME=V1,V2,...",
        help="one panel per value of a design parameter (see `skidsteer params`), one "
        "parameter at a time; the controller's model follows the machine; repeatable",
    )
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument(
        "--controller",
        type=lambda t: t if t == "both" else _controller(t),
        default="both",
        metavar="baseline|predictive|both|MODULE:NAME",
        help="controller (default both: baseline and predictive)",
    )
    s.add_argument(
        "--executor",
        default="threads",
        help="threads (here), processes, dask (a local cluster) or tcp://HOST:PORT (a Dask "
        "scheduler)",
    )
    s.add_argument(
        "--workers",
        type=_whole(1, 256),
        default=None,
        help="processes or Dask workers (default: one per CPU)",
    )
    s.add_argument(
        "--out",
        default=None,
        metavar="STEM",
        help="STEM.csv (the cells; an existing one is resumed), STEM.boundary.csv, STEM.png "
        "(default: recordings/map_SCENARIO)",
    )
    s.add_argument("--json", action="store_true", help="print the boundary as JSON")
    s.add_argument(
        "--allow-large",
        action="store_true",
        help="run beyond the work and memory limits (skidsteer/run/budget.py)",
    )
    s.set_defaults(func=cmd_map)


def cmd_paper(args: argparse.Namespace) -> int:
    from skidsteer.studies import paper

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a directory")
    if not out.exists():
        if not (out.parent if str(out.parent) else Path(".")).is_dir():
            raise UsageError(f"--out {str(out)!r}: directory {str(out.parent)!r} does not exist")
        out.mkdir()
    _check_output(out / "report.md", "--out", ".md", written=[out / "report.html"])
    resolution = paper.REDUCED if args.quick else paper.FULL
    print(f"paper report ({resolution.name} resolution) into {out}", file=sys.stderr)
    with _naming(out):
        report = paper.make_report(out, resolution, paper.stderr_progress)
    print(f"wrote {out / 'report.md'} and {out / 'report.html'} ({len(report.rows)} rows)")
    return 0


def _add_paper_parser(sub: Any) -> None:
    s = sub.add_parser("paper", help="every result of the paper beside this project's (report)")
    s.add_argument("--out", default="docs/paper", metavar="DIR", help="DIR/report.md, .html")
    s.add_argument("--quick", action="store_true", help="reduced resolution (as the test runs)")
    s.set_defaults(func=cmd_paper)


def add_parsers(sub: Any) -> None:
    """The commands' parsers, each next to its command's options."""
    s = sub.add_parser("compare", help="baseline against predictive control on a scenario")
    s.add_argument("scenario", nargs="?", default="lower-fast", help="built-in name or FILE.toml")
    s.add_argument("--payload-kg", type=_payload_range, default="0,75,150,400,840")
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--plot", default=None, metavar="FILE.png", help="v, dp, quadrant per payload")
    _sensors_arg(s)
    s.add_argument(
        "--controller",
        type=_controller,
        action="append",
        metavar="MODULE:NAME",
        help="a controller of your own compared beside the two (docs/controllers.md); repeatable",
    )
    s.add_argument(
        "--robustness",
        action="store_true",
        help="each payload over bulk modulus +-20 %% x seal friction +-30 %% in the machine "
        "only (the observer and controller keep the nominal model); worst case last",
    )
    s.add_argument("--json", action="store_true")
    s.add_argument(
        "--allow-large",
        action="store_true",
        help="run beyond the work and memory limits (skidsteer/run/budget.py)",
    )
    s.set_defaults(func=cmd_compare)
    s = sub.add_parser(
        "tradeoff",
        help="ROC: lead against false-alarm rate of the observer's alarm and a practitioner's "
        "alarms, per sensor preset",
    )
    s.add_argument(
        "--sensors",
        type=lambda t: [v for v in t.split(",") if v],
        default=["ideal", "realistic"],
        help="sensor presets, a comma list of ideal, realistic",
    )
    s.add_argument(
        "--seeds",
        type=_number_list,
        default=_number_list("1,2,3"),
        help="noise seeds of the realistic preset (comma list; ideal runs one)",
    )
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--out", default=DEFAULT_TRADEOFF_OUT, help="path stem for CSV and PNG")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_tradeoff)
    s = sub.add_parser("sweep", help="run and score a scenario over payloads")
    s.add_argument("scenario", help="built-in name (see `skidsteer scenarios`) or FILE.toml")
    s.add_argument(
        "--payload-kg",
        type=_payload_range,
        default="0:840:120",
        help="START:STOP:STEP or a comma list (default 0:840:120)",
    )
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--seed", type=_seed, default=0)
    _controller_arg(s)
    _plant_set_arg(s)
    s.add_argument("--out", default=None, help="path stem for the CSV and PNG")
    s.add_argument("--json", action="store_true")
    s.add_argument(
        "--sensors",
        type=lambda t: [v for v in t.split(",") if v],
        default=None,
        help="sensor presets to sweep, a comma list of ideal, realistic (each gets its rows; "
        "default: the scenario's sensors)",
    )
    s.add_argument(
        "--allow-large",
        action="store_true",
        help="run beyond the work and memory limits (skidsteer/run/budget.py)",
    )
    s.set_defaults(func=cmd_sweep)
    _add_map_parser(sub)
    _add_paper_parser(sub)
