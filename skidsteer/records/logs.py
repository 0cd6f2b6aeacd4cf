"""Measured logs: a machine's CSV (or a foreign MCAP) mapped onto the recording's signals.

A map file (TOML) names, for each signal the observer needs, the log's column, its unit and
an optional scale and offset (``value_SI = (raw * scale + offset) * unit``)::

    [log]
    time_column = "time_ms"       # or the MCAP message's log time when omitted for MCAP
    time_unit = "ms"
    topic = "/lift"               # MCAP only: the topic whose messages hold the columns

    [signals.p_a_pa]
    column = "PA_psi"
    unit = "psi"                  # Pa, kPa, MPa, bar, psi; m, mm, cm, in; rad, deg;
                                  # m^3/rev, cm^3/rev, cc/rev, in^3/rev, percent (of V_max);
                                  # "-", percent (joystick)

Required: ``p_a_pa``, ``p_b_pa``, one of ``disp_m3`` (the measured displacement) or
``disp_cmd_m3`` (its command), one of ``x_m`` (cylinder extension) or ``phi_rad`` (boom angle).
Optional: ``operator_cmd``, ``p_charge_pa``.

A boom angle becomes a cylinder extension through the logged machine's kinematics when the
map gives them as a table (extension against angle, monotonic)::

    [kinematics]
    phi = [-0.61, 0.0, 0.6, 1.2]      # boom angle, increasing
    phi_unit = "rad"                  # rad, deg
    x = [0.0, 0.21, 0.43, 0.63]       # cylinder extension at each angle
    x_unit = "m"                      # m, mm, cm, in

and through this machine's (its MJCF) otherwise, which is right only for this machine: the
import notes it, and ``identify`` warns.

The log is resampled onto the observer's sample grid (linear interpolation; the command by
zero-order hold, as a controller applies it). The recording it becomes holds only measured
signals: the ``/boom/state`` columns nobody measured (velocity, load force, m_eq, friction,
...) are NaN, and the metadata says ``truth: false`` with the list of measured signals.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydraulics.parameters import ParameterFileError, read_toml
from skidsteer import signals

PSI_PA = 6894.757293168  # NIST: 1 psi = 6.894757293168e3 Pa
IN_M = 0.0254
#: SI factor of each unit a map may name, by the kind of signal.
UNITS: dict[str, dict[str, float]] = {
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "psi": PSI_PA},
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": IN_M},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "displacement": {
        "m^3/rev": 1.0,
        "cm^3/rev": 1e-6,
        "cc/rev": 1e-6,
        "in^3/rev": IN_M**3,
        "percent": math.nan,  # of V_max: filled from the machine's specification
        "fraction": math.nan,
    },
    "command": {"-": 1.0, "percent": 0.01},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
}
TARGETS: dict[str, str] = {
    "p_a_pa": "pressure",
    "p_b_pa": "pressure",
    "p_charge_pa": "pressure",
    "disp_m3": "displacement",
    "disp_cmd_m3": "displacement",
    "x_m": "length",
    "phi_rad": "angle",
    "operator_cmd": "command",
}
ZERO_ORDER_HOLD = ("disp_cmd_m3", "operator_cmd")
#: Most observer samples an import makes (as a run's 1e7 steps): 14 h at 5 ms.
MAX_SAMPLES = 10_000_000
#: A log's samples at most this many observer samples apart, typically (its median interval):
#: coarser, the 6.5 Hz resonance is not in it (and usually the time unit is wrong).
MAX_MEDIAN_INTERVAL_SAMPLES = 4
#: A single interval longer than this many observer samples (and than 4 of the log's own
#: median intervals) is a gap: interpolated across, it would be fitted and observed as data.
MAX_GAP_SAMPLES = 4
#: A measured position this far outside the stroke is noted (a sensor's own slack is less).
STROKE_SLACK_M = 0.01


class LogError(ValueError):
    """A log or map that cannot be imported; the message names the file and the fix."""


@dataclass(frozen=True)
class ColumnMap:
    column: str
    unit: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class LogMap:
    time_column: str | None
    time_unit: str
    topic: str | None
    signals: dict[str, ColumnMap]
    source_text: str = ""
    #: (boom angle [rad], cylinder extension [m]) of the logged machine, or None
    kinematics: tuple[np.ndarray, np.ndarray] | None = None


def read_map(path: str | Path) -> LogMap:
    """Parse and check a map file (one-line LogError naming what is wrong)."""
    p = Path(path)
    try:
        data = read_toml(p, "map")
        text = p.read_text(encoding="utf-8")  # kept with the recording
    except ParameterFileError as exc:
        raise LogError(str(exc)) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise LogError(f"map {str(p)!r} is not a readable TOML file ({exc})") from None
    log = data.get("log", {})
    sigs = data.get("signals")
    if not isinstance(log, dict) or not isinstance(sigs, dict) or not sigs:
        raise LogError(f"map {str(p)!r} needs a [log] table and [signals.NAME] tables")
    # A misspelt key (``units = "psi"``) would leave its value out silently: refused.
    _known_keys(data, ("log", "signals", "kinematics"), "", p)
    _known_keys(log, ("time_column", "time_unit", "topic"), "[log] ", p)
    time_unit = log.get("time_unit", "s")
    if not isinstance(time_unit, str) or time_unit not in UNITS["time"]:
        raise LogError(f"map {str(p)!r}: time_unit {time_unit!r}; allowed {list(UNITS['time'])}")
    for key in ("time_column", "topic"):
        if key in log and not (isinstance(log[key], str) and log[key]):
            raise LogError(f"map {str(p)!r}: [log] {key} = {log[key]!r}; allowed: a name")
    out: dict[str, ColumnMap] = {}
    for name, spec in sigs.items():
        if name not in TARGETS:
            raise LogError(f"map {str(p)!r}: unknown signal {name!r}; allowed {sorted(TARGETS)}")
        if not isinstance(spec, dict) or not isinstance(spec.get("column"), str):
            raise LogError(f'map {str(p)!r}: [signals.{name}] needs column = "NAME"')
        _known_keys(spec, ("column", "unit", "scale", "offset"), f"[signals.{name}] ", p)
        unit = spec.get("unit", _default_unit(name))
        allowed = UNITS[TARGETS[name]]
        if not isinstance(unit, str) or unit not in allowed:
            raise LogError(
                f"map {str(p)!r}: [signals.{name}] unit {unit!r}; allowed {list(allowed)}"
            )
        nums = {}
        for key, default in (("scale", 1.0), ("offset", 0.0)):
            v = spec.get(key, default)
            bad = isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
            if bad or (key == "scale" and v == 0):
                raise LogError(
                    f"map {str(p)!r}: [signals.{name}] {key} = {v!r}; allowed: a finite number"
                    + (", not 0" if key == "scale" else "")
                )
            nums[key] = float(v)
        out[name] = ColumnMap(spec["column"], unit, nums["scale"], nums["offset"])
    missing = [n for n in ("p_a_pa", "p_b_pa") if n not in out]
    if (
        missing
        or not ({"disp_m3", "disp_cmd_m3"} & set(out))
        or not ({"x_m", "phi_rad"} & set(out))
    ):
        raise LogError(
            f"map {str(p)!r} must map p_a_pa, p_b_pa, disp_m3 or disp_cmd_m3, and x_m or "
            f"phi_rad (it maps {sorted(out)})"
        )
    tc = log.get("time_column")
    return LogMap(
        str(tc) if tc is not None else None,
        time_unit,
        str(log["topic"]) if "topic" in log else None,
        out,
        text,
        _read_kinematics(data.get("kinematics"), str(p)),
    )


def _read_kinematics(table: Any, where: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The map's [kinematics] table as (phi [rad], x [m]); LogError naming what is wrong."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise LogError(f"map {where!r}: kinematics must be a table [kinematics]")
    arrays = []
    for key, kind, unit_key in (("phi", "angle", "phi_unit"), ("x", "length", "x_unit")):
        unit = table.get(unit_key, "rad" if kind == "angle" else "m")
        if not isinstance(unit, str) or unit not in UNITS[kind]:
            raise LogError(
                f"map {where!r}: [kinematics] {unit_key} {unit!r}; allowed {list(UNITS[kind])}"
            )
        v = table.get(key)
        if (
            not isinstance(v, list)
            or len(v) < 2
            or not all(isinstance(e, int | float) and not isinstance(e, bool) for e in v)
            or not all(math.isfinite(e) for e in v)
        ):
            raise LogError(
                f"map {where!r}: [kinematics] {key} = {v!r} must be a list of at least two "
                "finite numbers"
            )
        arrays.append(np.asarray(v, dtype=float) * UNITS[kind][unit])
    phi, x = arrays
    if len(phi) != len(x):
        raise LogError(
            f"map {where!r}: [kinematics] phi has {len(phi)} values and x {len(x)}; "
            "they must pair up"
        )
    if np.any(np.diff(phi) <= 0.0):
        raise LogError(f"map {where!r}: [kinematics] phi must be strictly increasing")
    dx = np.diff(x)
    if not (np.all(dx > 0.0) or np.all(dx < 0.0)):
        raise LogError(f"map {where!r}: [kinematics] x must be strictly monotonic in phi")
    unknown = sorted(set(table) - {"phi", "x", "phi_unit", "x_unit"})
    if unknown:
        raise LogError(
            f"map {where!r}: [kinematics] unknown key {unknown[0]!r}; allowed phi, phi_unit, "
            "x, x_unit"
        )
    return phi, x


def _known_keys(table: dict[str, Any], allowed: tuple[str, ...], where: str, p: Path) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise LogError(
            f"map {str(p)!r}: {where}unknown key {unknown[0]!r}; allowed {list(allowed)}"
        )


def _default_unit(name: str) -> str:
    return {"pressure": "Pa", "displacement": "m^3/rev", "length": "m", "angle": "rad"}.get(
        TARGETS[name], "-"
    )


def read_table(path: str | Path, log_map: LogMap) -> dict[str, np.ndarray]:
    """The log's columns as float arrays: a CSV with a header line, or an MCAP file whose
    ``topic`` messages (protobuf or JSON) carry the mapped fields."""
    p = Path(path)
    if p.suffix.lower() == ".mcap":
        return _read_mcap_table(p, log_map)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise LogError(f"log {str(p)!r} is not a readable text file ({exc})") from None
    reader = csv.reader(io.StringIO(text))
    rows, lines = [], []
    try:
        for r in reader:
            if r and not r[0].lstrip().startswith("#"):
                rows.append(r)
                lines.append(reader.line_num)
    except csv.Error as exc:
        raise LogError(f"log {str(p)!r} line {reader.line_num}: not CSV ({exc})") from None
    if len(rows) < 3:
        raise LogError(f"log {str(p)!r} needs a header line and at least two rows")
    header = [h.strip() for h in rows[0]]
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:  # the second would replace the first's data silently
        raise LogError(f"log {str(p)!r}: column(s) {twice} appear more than once in the header")
    data = np.empty((len(rows) - 1, len(header)))
    for i, (r, line) in enumerate(zip(rows[1:], lines[1:])):
        if len(r) != len(header):
            raise LogError(
                f"log {str(p)!r} line {line}: {len(r)} values; the header has {len(header)}"
            )
        for j, v in enumerate(r):
            try:
                data[i, j] = float(v)
            except ValueError:
                raise LogError(
                    f"log {str(p)!r} line {line}, column {header[j]!r}: {v!r} is not a number"
                ) from None
    out = {h: data[:, i] for i, h in enumerate(header)}
    out[LINE_KEY] = np.asarray(lines[1:], dtype=float)
    return out


#: The reserved table entry holding each row's line in the CSV (message number in an MCAP),
#: so that an error names where the bad value is.
LINE_KEY = "#line"


def _columns(table: dict[str, np.ndarray]) -> list[str]:
    return sorted(k for k in table if k != LINE_KEY)


def _read_mcap_table(p: Path, log_map: LogMap) -> dict[str, np.ndarray]:
    import json

    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    if log_map.topic is None:
        raise LogError(f'map: an MCAP log needs [log] topic = "/TOPIC" ({str(p)!r})')
    from skidsteer.records.recording import verify_checksums

    try:
        verify_checksums(p)  # mcap's reader does not check the summary's CRC
    except ValueError as exc:
        raise LogError(str(exc)) from None
    cols: dict[str, list[float]] = {}
    times: list[float] = []
    try:
        with open(p, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
            for schema, channel, message in reader.iter_messages(topics=[log_map.topic]):
                if channel.message_encoding == "json":
                    fields = json.loads(message.data)
                else:
                    decoded = DecoderFactory().decoder_for(channel.message_encoding, schema)
                    msg = decoded(message.data)
                    # every field, zeros too (ListFields leaves out fields at their default)
                    fields = {f.name: getattr(msg, f.name) for f in msg.DESCRIPTOR.fields}
                times.append(message.log_time / 1e9)
                for k, v in fields.items():
                    if isinstance(v, int | float) and not isinstance(v, bool):
                        cols.setdefault(k, []).append(float(v))
    except Exception as exc:  # a foreign file: whatever the reader raises, one line
        raise LogError(f"log {str(p)!r} is not a readable MCAP file ({exc})") from None
    if len(times) < 2:
        raise LogError(f"log {str(p)!r}: topic {log_map.topic!r} has fewer than two messages")
    out = {k: np.asarray(v) for k, v in cols.items() if len(v) == len(times)}
    out["log_time_s"] = np.asarray(times)
    out[LINE_KEY] = np.arange(1.0, len(times) + 1.0)
    return out


def convert(table: dict[str, np.ndarray], log_map: LogMap, v_max_m3: float, where: str):
    """(t_s, {signal: SI values}) from the raw columns."""
    tc = log_map.time_column or ("log_time_s" if "log_time_s" in table else None)
    line = table.get(LINE_KEY, np.arange(1.0, len(next(iter(table.values()))) + 1.0))
    row = "line" if "log_time_s" not in table else "message"
    if tc is None:
        raise LogError(
            f'{where}: the map needs [log] time_column = "NAME" for a CSV log; columns '
            f"{_columns(table)}"
        )
    if tc not in table or tc == LINE_KEY:
        raise LogError(f"{where}: time column {tc!r} not found; columns {_columns(table)}")
    t = np.asarray(table[tc], dtype=float) * UNITS["time"][log_map.time_unit]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        i = int(bad[0])
        raise LogError(
            f"{where} {row} {line[i]:.0f}: time {tc!r} = {float(table[tc][i])!r}; allowed: finite, "
            "strictly increasing numbers"
        )
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:
        i = int(back[0]) + 1
        raise LogError(
            f"{where} {row} {line[i]:.0f}: time {tc!r} = {table[tc][i]:.10g} after "
            f"{table[tc][i - 1]:.10g}; allowed: strictly increasing time"
        )
    out = {}
    for name, cm in log_map.signals.items():
        if cm.column not in table or cm.column == LINE_KEY:
            raise LogError(
                f"{where}: column {cm.column!r} (for {name}) not found; columns {_columns(table)}"
            )
        raw = np.asarray(table[cm.column], dtype=float)
        bad = np.flatnonzero(~np.isfinite(raw))
        if bad.size:
            i = int(bad[0])
            raise LogError(
                f"{where} {row} {line[i]:.0f}, column {cm.column!r} (for {name}): "
                f"{float(raw[i])!r}; allowed: finite numbers (cut the log or fill the gap)"
            )
        factor = UNITS[TARGETS[name]][cm.unit]
        if math.isnan(factor):  # percent / fraction of V_max
            factor = v_max_m3 * (0.01 if cm.unit == "percent" else 1.0)
        out[name] = (raw * cm.scale + cm.offset) * factor
        if not np.all(np.isfinite(out[name])):  # finite raw values, a scale that overflows
            raise LogError(
                f"{where}: column {cm.column!r} (for {name}) overflows with scale {cm.scale!r} "
                f"and unit {cm.unit!r}; allowed: values finite in SI units"
            )
    return t, out


def check_sampling(t: np.ndarray, sample_time_s: float, where: str, time_unit: str) -> None:
    """Refuse a log too coarse for the observer, or with a gap (LogError, one line)."""
    dt = np.diff(t)
    median = float(np.median(dt))
    if median > MAX_MEDIAN_INTERVAL_SAMPLES * sample_time_s:
        raise LogError(
            f"log {where!r}: its samples are {median:.6g} s apart (median); allowed: at most "
            f"{MAX_MEDIAN_INTERVAL_SAMPLES * sample_time_s:g} s, {MAX_MEDIAN_INTERVAL_SAMPLES} "
            f"observer samples (is the map's time_unit {time_unit!r} right?)"
        )
    limit = max(MAX_GAP_SAMPLES * sample_time_s, 4.0 * median)
    gaps = np.flatnonzero(dt > limit)
    if gaps.size:
        i = int(gaps[0])
        raise LogError(
            f"log {where!r}: no sample from t = {t[i]:.6g} s to {t[i + 1]:.6g} s "
            f"({gaps.size} gap{'s' if gaps.size > 1 else ''} longer than {limit:g} s); "
            "allowed: no gaps (cut the log at the gap and import each part)"
        )


def resample(t: np.ndarray, values: dict[str, np.ndarray], sample_time_s: float):
    """Onto t0 + k T (k = 0 .. while inside the log): linear interpolation, commands by
    zero-order hold; a grid point within 1e-6 T of a log sample takes that sample."""
    n = int(math.floor((t[-1] - t[0]) / sample_time_s + 1e-6)) + 1
    grid = t[0] + sample_time_s * np.arange(n)
    out = {}
    for name, v in values.items():
        if name in ZERO_ORDER_HOLD:
            j = np.searchsorted(t, grid + 1e-6 * sample_time_s, side="right") - 1
            out[name] = v[np.clip(j, 0, len(v) - 1)]
        else:
            out[name] = np.interp(grid, t, v)
    return grid - t[0], out, float(t[0])


def import_log(
    log_path: str | Path, map_path: str | Path, out: str | Path, params: Any = None
) -> dict[str, Any]:
    """Map, convert and resample a log and write it as a recording; return its summary."""
    from hydraulics.circuit import quadrant
    from skidsteer.records.recording import write_recording
    from skidsteer.records.run_file import package_versions
    from skidsteer.run.params import RunParams

    params = params or RunParams()
    T = params.observer.sample_time_s
    if abs(T - params.control.period_s) > 1e-12:  # as a run: the model is discretised at it
        raise LogError(
            f"observer.sample_time_s={T!r} must equal control.period_s="
            f"{params.control.period_s!r}: the linear model and the observer are designed at "
            "that sample time, and a log resampled coarser aliases the pressure resonance"
        )
    log_map = read_map(map_path)
    table = read_table(log_path, log_map)
    t, sig = convert(table, log_map, params.hydraulics.pump.displacement_max_m3, str(log_path))
    if t[-1] - t[0] < 10 * T:
        raise LogError(f"log {str(log_path)!r} is shorter than 10 observer samples")
    if (t[-1] - t[0]) / T > MAX_SAMPLES:  # a time unit mistaken (ms read as s) would fill memory
        raise LogError(
            f"log {str(log_path)!r} spans {t[-1] - t[0]:.6g} s, more than {MAX_SAMPLES:.0e} "
            f"observer samples of {T:g} s; allowed: up to {MAX_SAMPLES * T / 3600:.3g} h "
            f"(is the map's time_unit {log_map.time_unit!r} right?)"
        )
    check_sampling(t, T, str(log_path), log_map.time_unit)
    t_s, sig, t0 = resample(t, sig, T)
    notes = []
    if "x_m" not in sig:
        if log_map.kinematics is not None:
            phi, x = log_map.kinematics
            lo, hi = float(np.min(sig["phi_rad"])), float(np.max(sig["phi_rad"]))
            if lo < phi[0] or hi > phi[-1]:
                raise LogError(
                    f"log {str(log_path)!r}: the boom angle spans {lo:.4g} to {hi:.4g} rad "
                    f"({math.degrees(lo):.4g} to {math.degrees(hi):.4g} deg), outside the map's "
                    f"[kinematics] {phi[0]:.4g} to {phi[-1]:.4g} rad ({math.degrees(phi[0]):.4g} "
                    f"to {math.degrees(phi[-1]):.4g} deg)"
                )
            sig["x_m"] = np.interp(sig["phi_rad"], phi, x)
            notes.append(ANGLE_FROM_MAP_KINEMATICS)
        else:
            sig["x_m"] = extension_from_angle(sig["phi_rad"])
            notes.append(ANGLE_FROM_THIS_MACHINE)
    stroke = params.hydraulics.cylinder.stroke_m
    x_lo, x_hi = float(np.min(sig["x_m"])), float(np.max(sig["x_m"]))
    if x_lo < -STROKE_SLACK_M or x_hi > stroke + STROKE_SLACK_M:
        notes.append(
            f"x_m spans {x_lo:.4g} to {x_hi:.4g} m, outside the stroke 0 to {stroke:g} m "
            "(x is the extension from fully retracted: check the position's unit and offset)"
        )
    if "disp_m3" not in sig:
        sig["disp_m3"] = sig["disp_cmd_m3"]
        notes.append(DISPLACEMENT_SUBSTITUTED)
    if "disp_cmd_m3" not in sig:
        sig["disp_cmd_m3"] = sig["disp_m3"]
        notes.append(COMMAND_SUBSTITUTED)
    measured = sorted(log_map.signals)
    n = len(t_s)
    nan = np.full(n, np.nan)
    boom: dict[str, np.ndarray] = {}
    for s in signals.channel("boom"):
        boom[s.name] = sig.get(s.name, nan)
    boom["t_s"] = t_s
    boom["dp_pa"] = sig["p_a_pa"] - sig["p_b_pa"]
    boom["quadrant"] = quadrant(sig["disp_m3"], boom["dp_pa"]).astype(np.int32)
    raw = Path(log_path).read_bytes()
    meta = {
        "name": Path(log_path).stem,
        "description": f"imported log {Path(log_path).name}",
        "source": "import",
        "truth": False,
        "measured_signals": measured,
        "derived_signals": ["dp_pa", "quadrant"],
        "notes": notes,
        "log_file": Path(log_path).name,
        "log_sha256": hashlib.sha256(raw).hexdigest(),
        "log_start_s": t0,
        "map": log_map.source_text,
        "sample_time_s": T,
        "duration_s": float(t_s[-1]),
        "payload_kg": None,
        "parameters": params.as_flat_dict(),
        "package_versions": package_versions(),
    }
    write_recording(out, boom=boom, metadata=meta)
    return {"path": str(out), "samples": n, "duration_s": float(t_s[-1]), "notes": notes}


def extension_from_angle(phi_rad: np.ndarray) -> np.ndarray:
    """Cylinder extension of this machine's boom at ``phi_rad`` (its MJCF kinematics)."""
    from skidsteer.machine.multibody import Machine

    m = Machine(0.0)
    lo, hi = m.lift_range_rad()
    grid = np.linspace(lo, hi, 201)
    ext = np.array([m.cylinder_length_at(p) for p in grid]) - m.retracted_length_m
    return np.interp(phi_rad, grid, ext)


def is_measured_only(metadata: dict[str, Any]) -> bool:
    """Whether a recording's metadata flags it as a measured log without multibody truth."""
    return metadata.get("truth") is False


def measured_log(rec: Any, metadata: dict[str, Any]):
    """The observer's view of a recording, :class:`observer.identification.MeasuredLog`: an
    imported log's own (measured) boom channel, or a simulated run's observer channel (what
    its sensors measured)."""
    from observer.identification import MeasuredLog
    from skidsteer.records.run_file import run_params_of

    T = run_params_of(metadata).observer.sample_time_s
    if is_measured_only(metadata):
        b = rec.boom
        return MeasuredLog(
            b["t_s"], b["disp_m3"], b["p_a_pa"], b["p_b_pa"], b["x_m"], b["disp_cmd_m3"], T
        )
    o = rec.observer
    if o is None or "disp_applied_m3" not in o:
        raise LogError("the recording has no measured signals (no /observer/state channel)")
    return MeasuredLog(
        o["t_s"],
        o["disp_meas_m3"],
        o["p_a_meas_pa"],
        o["p_b_meas_pa"],
        o["x_meas_m"],
        o["disp_applied_m3"],
        T,
    )


#: Notes in a measured log's metadata on how its cylinder position was found from the angle.
ANGLE_FROM_THIS_MACHINE = "x_m from phi_rad through this machine's kinematics"
ANGLE_FROM_MAP_KINEMATICS = "x_m from phi_rad through the map's [kinematics] table"
ANGLE_WARNING = (
    "the cylinder position comes from the logged boom angle through this machine's "
    "kinematics (models/skidsteer.xml): right only for this machine; for another, give its "
    "kinematics in the map's [kinematics] table (or log the position) and import again"
)

#: Notes in a measured log's metadata when one of the pump's signals stands in for the other:
#: the pump's lag tau_p cannot be identified from such a log.
DISPLACEMENT_SUBSTITUTED = "displacement not logged: its command stands in for it"
COMMAND_SUBSTITUTED = "command not logged: the measured displacement stands in for it"


def observer_run_params(metadata: dict[str, Any], model: Any, horizon_steps: int | None):
    """The run parameters an offline observer uses: the recording's, with the model's
    overrides (see :meth:`observer.identification.IdentifiedModel.overrides`) and the horizon."""
    from skidsteer.records.run_file import run_params_of

    rp = run_params_of(metadata)
    ov = dict(model.overrides()) if model is not None else {}
    if horizon_steps is not None:
        ov["observer.horizon_steps"] = float(horizon_steps)
    return rp.with_overrides(ov)


def observe_recording(
    path: str | Path, out: str | Path, model: Any = None, horizon_steps: int | None = None
) -> dict[str, Any]:
    """Run the streaming observer (Eq. 17-23) offline over a recording's measured signals with
    ``model`` (an :class:`observer.identification.IdentifiedModel`, or None: the recording's
    own parameters) and write ``out``: the recording with a new ``/observer/state``."""
    from observer.alarms import measurement_noise_std, observer_prediction_sigma_pa
    from observer.predictive import PredictiveObserver
    from skidsteer.records.recording import read_recording, write_recording
    from skidsteer.records.run_file import decode_metadata, package_versions
    from skidsteer.run.sensors import SENSOR_PRESETS

    rec = read_recording(path)
    meta = decode_metadata(rec.metadata)
    log = measured_log(rec, meta)
    rp = observer_run_params(meta, model, horizon_steps)
    if model is not None and abs(model.sample_time_s - log.sample_time_s) > 1e-12:
        # the model's discrete matrices are for its own sample time
        raise LogError(
            f"the model's sample time {model.sample_time_s:g} s differs from the log's "
            f"{log.sample_time_s:g} s (identify the model on a log of this sample time)"
        )
    sens = rp.sensors
    if is_measured_only(meta) or not (sens.pressure_noise_pa or sens.displacement_noise_m3):
        # A real log's noise is unknown here: the realistic preset's (assumed, typical).
        pre = SENSOR_PRESETS["realistic"]
        noise = measurement_noise_std(
            pre["sensors.pressure_noise_pa"],
            pre["sensors.displacement_noise_m3"],
            pre["sensors.pressure_quantum_pa"],
        )
    else:
        noise = measurement_noise_std(
            sens.pressure_noise_pa, sens.displacement_noise_m3, sens.pressure_quantum_pa
        )
    op = rp.observer
    sigma = observer_prediction_sigma_pa(PredictiveObserver(rp.hydraulics, op), noise)
    y = np.column_stack([log.disp_m3, log.p_a_pa, log.p_b_pa])
    o = replay_with_baselines(rp.hydraulics, op, y, log.u_m3, log.x_m, sigma)
    dp_meas = log.p_a_pa - log.p_b_pa
    n = len(log.t_s)
    obs = {
        "t_s": log.t_s,
        "dp_hat_pa": o["dp_hat_pa"],
        "dp_pred_pa": o["dp_pred_pa"],
        "horizon_s": np.full(n, op.horizon_s),
        "load_force_hat_n": o["load_force_hat_n"],
        "alarm": o["alarm"],
        "dp_pred_held_input_pa": o["dp_pred_held_input_pa"],
        "dp_pred_ramped_input_pa": o["dp_pred_ramped_input_pa"],
        "dp_pred_sigma_pa": np.where(dp_meas >= 0.0, sigma[0], sigma[1]),
        "disp_meas_m3": log.disp_m3,
        "p_a_meas_pa": log.p_a_pa,
        "p_b_meas_pa": log.p_b_pa,
        "dp_meas_pa": dp_meas,
        "x_meas_m": log.x_m,
        "disp_applied_m3": log.u_m3,
    }
    new_meta = dict(meta)
    new_meta["parameters"] = rp.as_flat_dict()
    new_meta["observer_offline"] = {
        "input": Path(path).name,
        "model": model.values if model is not None else "the recording's parameters",
        "model_source": getattr(model, "source", ""),
        "noise_std": list(noise),
    }
    new_meta["package_versions"] = package_versions()
    tf = None
    if rec.tf is not None:
        tf = rec.tf
    write_recording(
        out,
        boom=rec.boom,
        observer=obs,
        tf=tf,
        metadata=new_meta,
        attachments=rec.attachments,
    )
    return {
        "path": str(out),
        "samples": n,
        "alarms": int(np.sum(np.diff(np.concatenate([[0], o["alarm"].astype(int)])) == 1)),
    }


def replay_with_baselines(
    hydraulics: Any,
    params: Any,
    y: np.ndarray,
    u: np.ndarray,
    x_m: np.ndarray | None = None,
    sigma_pa: tuple[float, float] = (0.0, 0.0),
) -> dict[str, np.ndarray]:
    """:func:`observer.replay.replay` (Eq. 19-23 over a log, the future inputs read from
    ``u`` itself) with the scoring's RMS baselines beside the prediction, as a simulated run's
    observer computes them (:meth:`~observer.predictive.PredictiveObserver.baselines`: Eq. 20
    from the same x_hat(k+1) and load estimate with the present input held over the horizon,
    ``dp_pred_held_input_pa``, and with the last two inputs extrapolated,
    ``dp_pred_ramped_input_pa``; the input before the first sample is 0, as a run starts).

    ``y`` (N, 3) measured (V, p_A, p_B), ``u`` (N,) applied V_d, ``x_m`` (N,) the measured
    position (used only by a scheduled observer), ``sigma_pa`` the alarm's prediction noise.
    """
    from observer.alarms import observer_alarm
    from observer.predictive import PredictiveObserver

    obs = PredictiveObserver(hydraulics, params)
    n = obs.n
    rows = np.asarray(y, dtype=float).reshape(-1, 3)
    N = len(rows)
    u_list = np.asarray(u, dtype=float).tolist()
    u_pad = u_list + [u_list[-1] if N else 0.0] * n
    xs = [None] * N if x_m is None else np.asarray(x_m, dtype=float).tolist()
    names = ("dp_pred_pa", "dp_hat_pa", "load_force_hat_n")
    cols: dict[str, list[float]] = {k: [] for k in (*names, *RMS_BASELINE_COLUMNS)}
    u_prev = 0.0
    for k in range(N):
        y0, y1, y2 = rows[k]
        u_now = u_pad[k]
        cols["dp_pred_pa"].append(obs.update_floats(y0, y1, y2, u_now, u_pad[k + 1 : k + n], xs[k]))
        cols["dp_hat_pa"].append(obs.dp_hat_pa)
        cols["load_force_hat_n"].append(obs.load_hat_n)
        held, ramped = obs.baselines(u_now, u_prev)
        cols["dp_pred_held_input_pa"].append(held)
        cols["dp_pred_ramped_input_pa"].append(ramped)
        u_prev = u_now
    out = {k: np.array(v, dtype=float) for k, v in cols.items()}
    out["alarm"] = observer_alarm(params, rows[:, 1] - rows[:, 2], out["dp_pred_pa"], sigma_pa)
    return out


#: The observer channel's RMS baselines (skidsteer.signals), computed offline too.
RMS_BASELINE_COLUMNS = ("dp_pred_held_input_pa", "dp_pred_ramped_input_pa")
