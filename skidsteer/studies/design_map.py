"""Design map: where pump mode oscillation happens over payload, lowering speed and design.

The paper's remedies (section 2): "reducing cylinder velocity and/or seal friction, increasing
static cylinder loads, and increasing the alpha ratio". A map runs one scenario over a grid of

* payloads (the static cylinder load),
* speeds: the fraction of the scenario's joystick command, every breakpoint's command scaled
  by it (the ramp keeps its timing, so both the speed and the acceleration asked scale),
* panels: the nominal machine, or one panel per value of each ``vary`` parameter, changed one
  at a time (``hydraulics.cylinder.rod_m`` sets alpha, ``hydraulics.friction.coulomb_n`` the
  seal friction, any name from ``skidsteer params``),
* controllers: ``baseline`` and/or ``predictive``.

A varied parameter is a design change, not a model error: it goes into the run's
``overrides``, so the controller's and the observer's nominal model follow the machine (a
re-designed machine is commissioned with its own data). ``skidsteer compare --robustness``
and ``--plant-set`` are the place for model error.

Each cell is one run, scored by :func:`score_run`. The cells of one (controller, panel, speed)
row of payloads run as one :func:`skidsteer.run.batch.simulate_batch`, in this process or as
tasks of any ``concurrent.futures.Executor`` (a process pool, a Dask client's executor). The
rows are appended to the table as their batch completes (one write, flushed), so a killed map
re-run with the same table skips the cells it holds; when all cells are done the table is
rewritten whole (atomically) in grid order, so a resumed map gives the same bytes as an
uninterrupted one.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skidsteer.machine.multibody import PAYLOAD_MAX_KG, validate_payload_kg
from skidsteer.records.atomic import atomic_target
from skidsteer.run.operator import JoystickProfile
from skidsteer.run.params import RunParams
from skidsteer.run.scenarios import CONTROLLERS, Scenario, is_controller_spec

#: A cell oscillates with at least this many III<->IV switches (two round trips): a single
#: dip into III and back is 2. On the default machine an oscillating lowering switches
#: 18-32 times in 3 s and every other cell 0 times, so the map does not hinge on this value.
MIN_SWITCHES = 4
#: The velocity swing is taken once the (delayed) joystick has been on its lowering plateau
#: this long: the ramp's own transient is over (control_metrics' 0.5 s as well).
SETTLE_S = 0.5
SPEED_MIN = 0.01  # below 1 % of full joystick the scaled command is lost in the dead band

COLUMNS = (
    "inputs",
    "scenario",
    "controller",
    "panel",
    "vary_name",
    "vary_value",
    "speed",
    "payload_kg",
    "area_ratio",
    "quadrant_switches",
    "oscillating",
    "v_swing_mps",
    "dp_min_pa",
    "time_in_iii_s",
)
BOUNDARY_COLUMNS = (
    "controller",
    "panel",
    "vary_name",
    "vary_value",
    "speed",
    "oscillating_cells",
    "last_oscillating_kg",
    "boundary_kg",
)
NOMINAL = "nominal"


class MapTableError(ValueError):
    """The output table cannot be resumed: not a map table, damaged, or of other inputs."""


@dataclass(frozen=True)
class Panel:
    """One machine design: the nominal one, or ``vary_name`` set to ``vary_value``."""

    vary_name: str = ""
    vary_value: float = math.nan

    @property
    def label(self) -> str:
        return NOMINAL if not self.vary_name else f"{self.vary_name}={self.vary_value:.12g}"

    def overrides(self) -> dict[str, float]:
        return {self.vary_name: self.vary_value} if self.vary_name else {}


@dataclass(frozen=True)
class MapSpec:
    """What a map runs: ``scenario`` over ``payloads_kg`` x ``speeds`` for each panel of
    ``vary`` (none: the nominal machine) and each of ``controllers``; ``overrides`` (dotted
    names, ``--set``) apply to every cell, before the panel's own."""

    scenario: Scenario
    payloads_kg: tuple[float, ...]
    speeds: tuple[float, ...]
    vary: tuple[tuple[str, tuple[float, ...]], ...] = ()
    controllers: tuple[str, ...] = CONTROLLERS
    overrides: Mapping[str, float] = dataclasses.field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "payloads_kg", tuple(validate_payload_kg(float(p)) for p in self.payloads_kg)
        )
        object.__setattr__(self, "speeds", tuple(validate_speed(s) for s in self.speeds))
        object.__setattr__(
            self, "vary", tuple((n, tuple(float(v) for v in vs)) for n, vs in self.vary)
        )
        object.__setattr__(self, "overrides", dict(self.overrides))
        if not self.payloads_kg or not self.speeds:
            raise ValueError("a map needs at least one payload and one speed")
        for name in ("payloads_kg", "speeds"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name} {list(values)} repeats a value")
        for c in self.controllers:
            if not isinstance(c, str) or not is_controller_spec(c):
                raise ValueError(
                    f"controller {c!r}; allowed: {', '.join(CONTROLLERS)} or module:Name"
                )
        base = RunParams().with_overrides(dict(self.scenario.overrides))
        base = base.with_overrides(self.overrides)
        names = [n for n, _ in self.vary]
        if len(set(names)) != len(names):
            raise ValueError(f"--vary names {names} repeat a parameter; give its values once")
        for name, values in self.vary:
            if not values or len(set(values)) != len(values):
                raise ValueError(f"--vary {name}={list(values)}: need distinct values")
            for v in values:
                try:
                    base.with_override(name, v)
                except KeyError as exc:
                    raise ValueError(f"--vary {name}={v:g}: {exc.args[0]}") from None
                except ValueError as exc:
                    raise ValueError(f"--vary {name}={v:g}: {exc}") from None

    def panels(self) -> list[Panel]:
        """The nominal machine alone without ``vary``; else each value of each parameter."""
        if not self.vary:
            return [Panel()]
        return [Panel(name, v) for name, values in self.vary for v in values]

    def inputs_id(self) -> str:
        """What every cell shares (scenario, ``overrides``, seed), as 12 hex digits: a table
        written for other inputs is refused, not resumed."""
        sc = self.scenario
        text = json.dumps(
            {
                "scenario": sc.name,
                "joystick": sc.joystick.points(),
                "duration_s": sc.duration_s,
                "start_fraction": sc.start_fraction,
                "scenario_overrides": dict(sorted(sc.overrides.items())),
                "overrides": dict(sorted(self.overrides.items())),
                "seed": self.seed,
            },
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def cells(self) -> list[tuple[str, Panel, float, float]]:
        """(controller, panel, speed, payload) of every cell, in the table's order."""
        return [
            (c, panel, s, p)
            for panel in self.panels()
            for c in self.controllers
            for s in self.speeds
            for p in self.payloads_kg
        ]


def validate_speed(speed: float) -> float:
    """A joystick fraction in [SPEED_MIN, 1]."""
    s = float(speed)
    if not math.isfinite(s) or not SPEED_MIN <= s <= 1.0:
        raise ValueError(
            f"speed {speed!r} is outside the allowed range [{SPEED_MIN:g}, 1] (a fraction of "
            "the joystick command)"
        )
    return s


def scaled_scenario(sc: Scenario, speed: float) -> Scenario:
    """``sc`` with every joystick command times ``speed`` (breakpoint times kept)."""
    s = validate_speed(speed)
    j = sc.joystick
    return dataclasses.replace(
        sc, joystick=JoystickProfile(j.times_s, tuple(u * s for u in j.commands))
    )


#: The most panels (values of the varied parameters) a map draws: one heat map each per
#: controller, 2.6 inches wide; beyond some forty the figure is no longer readable.
MAX_PANELS = 40


def parse_grid(text: str, flag: str) -> list[float]:
    """``START:STOP:STEP`` (STOP included) or ``V1,V2,...`` or ``V``; values rounded to 12
    significant digits (``0.2:1:0.1`` gives 0.3, not 0.30000000000000004)."""
    try:
        if ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if not (math.isfinite(start) and math.isfinite(stop) and step > 0 and stop >= start):
                raise ValueError(f"{flag} {text!r}: need finite START <= STOP and STEP > 0")
            n = math.floor((stop - start) / step + 1e-9) + 1
            if n > 10_000:
                raise ValueError(f"{flag} {text!r}: {n} values; at most 10000")
            values = [start + i * step for i in range(n)]
        else:
            values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        if str(exc).startswith(flag):
            raise
        raise ValueError(
            f"{flag} {text!r}: expected START:STOP:STEP, a comma list or one number"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{flag} {text!r}: need one or more finite numbers")
    return [float(f"{v:.12g}") for v in values]


def parse_vary(text: str) -> tuple[str, tuple[float, ...]]:
    """``NAME=V1,V2,...`` (NAME from ``skidsteer params``); the names and values are checked
    by :class:`MapSpec`."""
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(
            f"--vary {text!r} is malformed; expected NAME=V1,V2,... with NAME from "
            "`skidsteer params`"
        )
    return name, tuple(parse_grid(values, f"--vary {name}"))


# -- one cell -----------------------------------------------------------------------------------
def score_run(run: Any) -> dict[str, float]:
    """The figures of one cell, from the run's boom signals.

    ``quadrant_switches``: :meth:`~skidsteer.run.simulation.Run.quadrant_switches` (III<->IV while
    lowering); ``oscillating``: 1 with at least :data:`MIN_SWITCHES` of them; ``v_swing_mps``:
    peak-to-peak cylinder velocity over the samples where the joystick command, delayed by
    ``control.reference_delay_s``, has been on its lowering plateau (within 0.1 % of its most
    negative value) for :data:`SETTLE_S` (NaN if the scenario never lowers or the plateau is
    shorter); ``dp_min_pa``: the lowest pump pressure difference p_A - p_B of the run;
    ``time_in_iii_s``: time in quadrant III."""
    b = run.boom
    t, u, v = b["t_s"], b["operator_cmd"], b["v_mps"]
    dt = float(run.params.simulation.timestep_s)
    delay = float(run.params.control.reference_delay_s)
    u_low = float(np.min(u))
    swing = math.nan
    if u_low < 0.0:
        on = 0.999 * u_low
        settled = (np.interp(t - delay, t, u) <= on) & (np.interp(t - delay - SETTLE_S, t, u) <= on)
        if settled.any():
            swing = float(np.ptp(v[settled]))
    switches = run.quadrant_switches()
    return {
        "area_ratio": float(run.params.hydraulics.cylinder.area_ratio),
        "quadrant_switches": switches,
        "oscillating": int(switches >= MIN_SWITCHES),
        "v_swing_mps": swing,
        "dp_min_pa": float(np.min(b["dp_pa"])),
        "time_in_iii_s": float(np.count_nonzero(b["quadrant"] == 3)) * dt,
    }


def run_cells(
    scenario: Scenario,
    speed: float,
    payloads_kg: Sequence[float],
    overrides: Mapping[str, float],
    controller: str,
    seed: int = 0,
    threads: int | None = None,
) -> list[dict[str, float]]:
    """One batch: ``scenario`` at ``speed`` for each payload; the scored figures per payload
    (small dicts, cheap to send back from a worker process)."""
    from skidsteer.run.batch import simulate_batch

    runs = simulate_batch(
        scaled_scenario(scenario, speed),
        list(payloads_kg),
        dict(overrides),
        seed,
        controller=controller,
        threads=threads,
    )
    return [score_run(r) for r in runs]


# -- the table ----------------------------------------------------------------------------------
def _key(row: Mapping[str, Any]) -> tuple:
    """A cell's identity within one set of inputs (the nominal panel's value as 0)."""
    return (
        row["controller"],
        row["vary_name"],
        float(row["vary_value"]) if row["vary_name"] else 0.0,
        float(row["speed"]),
        float(row["payload_kg"]),
    )


def _cell_key(controller: str, panel: Panel, speed: float, payload: float) -> tuple:
    return (
        controller,
        panel.vary_name,
        panel.vary_value if panel.vary_name else 0.0,
        speed,
        payload,
    )


def _format(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)  # shortest text that reads back as the same float
    return str(value)


def _line(row: Mapping[str, Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_format(row[c]) for c in COLUMNS])
    return buf.getvalue()


_INT_COLUMNS = ("quadrant_switches", "oscillating")
_TEXT_COLUMNS = ("inputs", "scenario", "controller", "panel", "vary_name")


def _check_row(row: Mapping[str, Any], path: Path, n: int) -> None:
    """A row whose figures contradict each other was edited by hand (or damaged): refused."""
    switches = row["quadrant_switches"]
    bad = None
    if switches < 0:
        bad = f"quadrant_switches={switches} is negative"
    elif row["oscillating"] != int(switches >= MIN_SWITCHES):
        bad = (
            f"oscillating={row['oscillating']} does not follow from "
            f"quadrant_switches={switches} ({MIN_SWITCHES} or more oscillate)"
        )
    elif not is_controller_spec(row["controller"]):
        bad = f"controller={row['controller']!r} is neither a built-in nor module:Name"
    elif not (SPEED_MIN <= row["speed"] <= 1.0 and 0.0 <= row["payload_kg"] <= PAYLOAD_MAX_KG):
        bad = f"speed={row['speed']:g} or payload_kg={row['payload_kg']:g} is out of range"
    if bad:
        raise MapTableError(f"{str(path)!r} line {n}: {bad}; delete the file")


def read_table(path: str | os.PathLike[str]) -> tuple[list[dict[str, Any]], bool]:
    """The rows of a map table, and whether its last line was cut short (a killed map's last
    write; that fragment is dropped). A missing file is an empty table."""
    path = Path(path)
    if not path.exists():
        return [], False
    text = path.read_text(encoding="utf-8")
    cut = bool(text) and not text.endswith("\n")
    lines = text.splitlines(keepends=True)
    if cut:
        lines = lines[:-1]
    if not lines:
        return [], cut
    header = lines[0].rstrip("\n")
    if header != ",".join(COLUMNS):
        raise MapTableError(
            f"{str(path)!r} is not a design-map table (its header is {header[:60]!r}); "
            "choose another --out or delete it"
        )
    rows = []
    for n, fields in enumerate(csv.reader(lines[1:]), start=2):
        if len(fields) != len(COLUMNS):
            raise MapTableError(f"{str(path)!r} line {n} is damaged; delete the file")
        row: dict[str, Any] = {}
        try:
            for c, f in zip(COLUMNS, fields):
                row[c] = f if c in _TEXT_COLUMNS else int(f) if c in _INT_COLUMNS else float(f)
        except ValueError:
            raise MapTableError(f"{str(path)!r} line {n} is damaged; delete the file") from None
        _check_row(row, path, n)
        rows.append(row)
    return rows, cut


def _write_table(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    with atomic_target(path) as tmp, tmp.open("w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(COLUMNS) + "\n")
        fh.writelines(_line(r) for r in rows)


@dataclass
class MapResult:
    """The cells of a map in grid order, and how many of them the table held already."""

    spec: MapSpec
    rows: list[dict[str, Any]]
    skipped: int
    ran: int


def run_map(
    spec: MapSpec,
    table: str | os.PathLike[str],
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> MapResult:
    """Run the cells of ``spec`` that ``table`` (a CSV, created if missing) does not hold,
    appending each batch's rows as it completes; then rewrite ``table`` in grid order (the
    grid's cells first, any other cells of the same inputs after, sorted). With ``executor``
    each batch is one task (one thread each: the workers are the parallelism); without one the
    batches run here, one after another, each on :func:`skidsteer.run.batch.simulate_batch`'s
    threads. ``progress(done, total)`` counts cells, the skipped ones included."""
    table = Path(table)
    inputs = spec.inputs_id()
    old, cut = read_table(table)
    foreign = [r for r in old if r["inputs"] != inputs]
    if foreign:
        raise MapTableError(
            f"{str(table)!r} holds a map of other inputs (scenario {foreign[0]['scenario']!r}, "
            "--set or --seed differ); choose another --out or delete it"
        )
    have = {(_key(r)): r for r in old}
    if cut or not table.exists() or table.stat().st_size == 0:
        _write_table(old, table)  # a header to append to; a cut line dropped first
    cells = spec.cells()
    total = len(cells)
    todo: dict[tuple, list[float]] = {}
    panels = {p.label: p for p in spec.panels()}
    for c, panel, s, p in cells:
        if (_cell_key(c, panel, s, p)) not in have:
            todo.setdefault((c, panel.label, s), []).append(p)
    skipped = total - sum(len(v) for v in todo.values())
    done = skipped
    if progress:
        progress(done, total)

    def overrides_of(panel: Panel) -> dict[str, float]:
        return {**spec.overrides, **panel.overrides()}

    def record(job: tuple, scores: list[dict[str, float]]) -> None:
        nonlocal done
        c, label, s = job
        panel = panels[label]
        new = []
        for p, sc in zip(todo[job], scores):
            row = {
                "inputs": inputs,
                "scenario": spec.scenario.name,
                "controller": c,
                "panel": label,
                "vary_name": panel.vary_name,
                "vary_value": panel.vary_value,
                "speed": s,
                "payload_kg": p,
                **sc,
            }
            new.append(row)
            have[(_key(row))] = row
        # one write per batch, flushed: a kill loses at most this batch (or cuts its line)
        with table.open("a", encoding="utf-8", newline="") as fh:
            fh.write("".join(_line(r) for r in new))
            fh.flush()
        done += len(new)
        if progress:
            progress(done, total)

    jobs = list(todo)
    if executor is None:
        for job in jobs:
            c, label, s = job
            record(
                job,
                run_cells(spec.scenario, s, todo[job], overrides_of(panels[label]), c, spec.seed),
            )
    else:
        futures = {
            executor.submit(
                run_cells,
                spec.scenario,
                job[2],
                todo[job],
                overrides_of(panels[job[1]]),
                job[0],
                spec.seed,
                1,
            ): job
            for job in jobs
        }
        try:
            for f in concurrent.futures.as_completed(futures):
                record(futures[f], f.result())
        finally:
            for f in futures:
                f.cancel()
    order = [(_cell_key(*cell)) for cell in cells]
    rows = [have[k] for k in order]
    in_grid = set(order)
    extra = sorted((r for k, r in have.items() if k not in in_grid), key=lambda r: _key(r))
    _write_table(rows + extra, table)
    return MapResult(spec, rows, skipped, total - skipped)


# -- the boundary -------------------------------------------------------------------------------
def boundary(result: MapResult) -> list[dict[str, Any]]:
    """Per (controller, panel, speed): how many payloads oscillate, the heaviest that does
    (NaN: none), and ``boundary_kg``, the payload at which oscillation stops: half-way between
    the heaviest oscillating payload and the next one of the grid (where the heat map's
    contour crosses that row); the grid's first payload if none oscillates, NaN if the
    heaviest does (the boundary lies beyond the grid)."""
    spec = result.spec
    pays = list(spec.payloads_kg)
    order = sorted(range(len(pays)), key=lambda i: pays[i])
    grid = sorted(pays)
    by_cell = {(_key(r)): r for r in result.rows}
    out = []
    for panel in spec.panels():
        for c in spec.controllers:
            for s in spec.speeds:
                osc = [by_cell[(_cell_key(c, panel, s, pays[i]))]["oscillating"] for i in order]
                hits = [i for i, o in enumerate(osc) if o]
                if not hits:
                    last, edge = math.nan, grid[0]
                elif hits[-1] == len(grid) - 1:
                    last, edge = grid[-1], math.nan
                else:
                    last = grid[hits[-1]]
                    edge = 0.5 * (last + grid[hits[-1] + 1])
                out.append(
                    {
                        "controller": c,
                        "panel": panel.label,
                        "vary_name": panel.vary_name,
                        "vary_value": panel.vary_value,
                        "speed": s,
                        "oscillating_cells": len(hits),
                        "last_oscillating_kg": last,
                        "boundary_kg": edge,
                    }
                )
    return out


def region_cells(result: MapResult, controller: str, panel: Panel | None = None) -> int:
    """Oscillating cells of ``controller`` (in ``panel``, default: all panels)."""
    return sum(
        int(r["oscillating"])
        for r in result.rows
        if r["controller"] == controller and (panel is None or r["panel"] == panel.label)
    )


def write_boundary(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> None:
    with atomic_target(path) as tmp, tmp.open("w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(BOUNDARY_COLUMNS)
        w.writerows([_format(r[c]) for c in BOUNDARY_COLUMNS] for r in rows)


# -- the figure ---------------------------------------------------------------------------------
def _edges(centres: Sequence[float]) -> np.ndarray:
    c = np.asarray(sorted(centres), dtype=float)
    if c.size == 1:
        half = 0.5 * max(abs(c[0]) * 0.1, 1e-3)
        return np.array([c[0] - half, c[0] + half])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def plot_map(
    result: MapResult, bounds: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]
) -> None:
    """Heat maps of III<->IV switches over payload (x) and speed (y): one row per ``vary``
    parameter (or one for the nominal machine), its values across, baseline and predictive
    side by side; the oscillation boundary as a contour (black) and ``boundary_kg`` (blue)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = result.spec
    groups: list[tuple[str, list[Panel]]] = (
        [(name, [Panel(name, v) for v in values]) for name, values in spec.vary]
        if spec.vary
        else [(NOMINAL, [Panel()])]
    )
    ctls = spec.controllers
    n_rows = len(groups)
    n_cols = max(len(p) for _, p in groups) * len(ctls)
    fig, axes = plt.subplots(
        n_rows,
        n_cols,
        figsize=(2.6 * n_cols + 1.2, 2.5 * n_rows + 0.7),
        squeeze=False,
        layout="constrained",
        sharex=True,
        sharey=True,
    )
    pays = sorted(spec.payloads_kg)
    speeds = sorted(spec.speeds)
    by_cell = {(_key(r)): r for r in result.rows}
    bounds_of: dict[tuple[str, str], list[tuple[float, float]]] = {}  # one pass: linear in panels
    for r in bounds:
        if r["oscillating_cells"] > 0 and math.isfinite(r["boundary_kg"]):
            bounds_of.setdefault((r["controller"], r["panel"]), []).append(
                (r["boundary_kg"], r["speed"])
            )
    bounds_of: dict[tuple[str, str], list[tuple[float, float]]] = {}  # one pass: linear in panels
    for r in bounds:
        if r["oscillating_cells"] > 0 and math.isfinite(r["boundary_kg"]):
            bounds_of.setdefault((r["controller"], r["panel"]), []).append(
                (r["boundary_kg"], r["speed"])
            )
    vmax = max([r["quadrant_switches"] for r in result.rows] + [MIN_SWITCHES])
    mesh = None
    for row_i, (_, panels) in enumerate(groups):
        for a in axes[row_i]:
            a.set_visible(False)
        for j, panel in enumerate(panels):
            for k, c in enumerate(ctls):
                ax = axes[row_i][j * len(ctls) + k]
                ax.set_visible(True)
                z = np.array(
                    [
                        [by_cell[(_cell_key(c, panel, s, p))]["quadrant_switches"] for p in pays]
                        for s in speeds
                    ],
                    dtype=float,
                )
                mesh = ax.pcolormesh(
                    _edges(pays), _edges(speeds), z, cmap="YlOrRd", vmin=0, vmax=vmax
                )
                osc = (z >= MIN_SWITCHES).astype(float)
                if len(pays) > 1 and len(speeds) > 1 and 0 < osc.sum() < osc.size:
                    ax.contour(pays, speeds, osc, levels=[0.5], colors="k", linewidths=1.2)
                b = bounds_of.get((c, panel.label), [])
                if b:
                    bx, by = zip(*sorted(b, key=lambda t: t[1]))
                    ax.plot(bx, by, "o-", color="tab:blue", ms=3.5, lw=0.8)
                alpha = by_cell[(_cell_key(c, panel, speeds[0], pays[0]))]["area_ratio"]
                n_osc = int(osc.sum())
                name = (  # rod_m=0.045: the row names the group
                    f"{panel.vary_name.rpartition('.')[2]}={panel.vary_value:.12g}"
                    if panel.vary_name
                    else NOMINAL
                )
                ax.set_title(
                    f"{c}: {name}\nalpha {alpha:.3f}, {n_osc}/{osc.size} cells oscillate",
                    fontsize=8,
                )
                ax.tick_params(labelsize=7)
    for a in axes[-1]:
        a.set_xlabel("payload [kg]", fontsize=8)
    for a in axes[:, 0]:
        a.set_ylabel("joystick speed fraction", fontsize=8)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, shrink=0.8, label="III<->IV switches")
    for (name, _), a in zip(groups, axes[:, 0]):
        if name != NOMINAL:
            a.set_ylabel(f"{name}\njoystick speed fraction", fontsize=7)
    fig.suptitle(
        f"{spec.scenario.name}: III<->IV switches; black line: boundary of {MIN_SWITCHES}+ "
        "switches, blue: payload where oscillation stops",
        fontsize=9,
    )
    with atomic_target(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


# -- executors ----------------------------------------------------------------------------------
EXECUTORS = ("threads", "processes", "dask")


@contextlib.contextmanager
def open_executor(kind: str, workers: int | None = None) -> Iterator[Executor | None]:
    """``threads``: none (the batches run here, on simulate_batch's threads); ``processes``: a
    process pool of ``workers`` (default: one per CPU); ``dask``: a local Dask cluster of
    ``workers`` single-threaded processes; ``tcp://HOST:PORT``: the Dask scheduler there."""
    if workers is not None and workers < 1:
        raise ValueError(f"workers={workers!r} must be 1 or more")
    n = workers or os.cpu_count() or 1
    if kind == "threads":
        yield None
    elif kind == "processes":
        import multiprocessing

        # spawn: a forked child would inherit MuJoCo's and numba's threads mid-flight
        with concurrent.futures.ProcessPoolExecutor(
            n, mp_context=multiprocessing.get_context("spawn")
        ) as ex:
            yield ex
    elif kind == "dask" or kind.startswith("tcp://"):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ValueError(
                f"executor {kind!r} needs dask.distributed: pip install -e '.[distributed]'"
            ) from None
        with contextlib.ExitStack() as stack:
            if kind == "dask":
                cluster = stack.enter_context(
                    LocalCluster(
                        n_workers=n,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                    )
                )
                client = stack.enter_context(Client(cluster))
            else:
                client = stack.enter_context(Client(kind))
            yield client.get_executor()
    else:
        raise ValueError(
            f"executor {kind!r}; allowed: {', '.join(EXECUTORS)} or tcp://HOST:PORT (a Dask "
            "scheduler)"
        )


def map_paths(stem: str | os.PathLike[str]) -> tuple[Path, Path, Path]:
    """The table ``STEM.csv``, the boundary ``STEM.boundary.csv`` and the figure ``STEM.png``
    (a ``.csv`` or ``.png`` given with the stem is dropped from it)."""
    stem = Path(stem)
    if stem.is_dir():
        raise ValueError(f"--out {str(stem)!r} is a directory; give a path stem such as DIR/map")
    if stem.suffix.lower() in (".csv", ".png"):
        stem = stem.with_suffix("")
    return tuple(stem.with_name(stem.name + s) for s in (".csv", ".boundary.csv", ".png"))


def write_map(result: MapResult, stem: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The boundary and the figure of a finished map beside its table (:func:`map_paths`)."""
    _, b_path, png = map_paths(stem)
    bounds = boundary(result)
    write_boundary(bounds, b_path)
    plot_map(result, bounds, png)
    return bounds
