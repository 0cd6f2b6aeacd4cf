"""Parameter machinery shared by every hydraulic component.

Each component owns a frozen dataclass; every field is declared once with its unit, its source
(or "assumed, typical") and its allowed range, and is validated when the dataclass is built
(Hopsan's one-declaration-per-parameter, with the check in ``__post_init__``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

Kind = str  # "float", "int" (a whole number) or "bool" (a switch)


def param(
    default: float,
    unit: str,
    source: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    doc: str = "",
    kind: Kind = "float",
) -> Any:
    """A dataclass field carrying unit, source, allowed range and kind."""
    return dataclasses.field(
        default=default,
        metadata={
            "unit": unit,
            "source": source,
            "gt": gt,
            "ge": ge,
            "lt": lt,
            "le": le,
            "doc": doc,
            "kind": kind,
        },
    )


def flag(default: bool, source: str, *, doc: str = "") -> Any:
    """A switch: a bool field, set from the command line as 0 or 1."""
    return param(default, "0/1", source, ge=0.0, le=1.0, doc=doc, kind="bool")


def whole(
    default: int, unit: str, source: str, *, ge: float | None = None, le: float | None = None
) -> Any:
    """A whole-number field (a count, a number of samples)."""
    return param(default, unit, source, ge=ge, le=le, kind="int")


def coerce(meta: Mapping[str, Any], value: float | bool, name: str) -> float | int | bool:
    """``value`` as the field's kind: a switch takes 0 or 1 (or a bool), a whole number a
    float without a fraction; anything else raises ValueError naming ``name``."""
    kind = meta.get("kind", "float")
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if value in (0, 1):
            return bool(value)
        raise ValueError(f"{name}={value!r}: a switch, allowed 0 or 1")
    if isinstance(value, bool):
        raise ValueError(f"{name}={value!r} is not a number; allowed {allowed_range(meta)}")
    if kind == "int":
        if not (isinstance(value, int) or (math.isfinite(value) and float(value).is_integer())):
            raise ValueError(
                f"{name}={value!r} is not a whole number; allowed {allowed_range(meta)}"
            )
        return int(value)
    return float(value)


def allowed_range(meta: Mapping[str, Any]) -> str:
    lo = (
        f"({meta['gt']:g}"
        if meta["gt"] is not None
        else (f"[{meta['ge']:g}" if meta["ge"] is not None else "(-inf")
    )
    hi = (
        f"{meta['lt']:g})"
        if meta["lt"] is not None
        else (f"{meta['le']:g}]" if meta["le"] is not None else "inf)")
    )
    return f"{lo}, {hi}"


@dataclass(frozen=True)
class Parameters:
    """Base of the component parameter sets: validates every numeric field on construction."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Parameters):
                continue
            meta = f.metadata
            if "unit" not in meta:
                continue
            name = f"{type(self).__name__}.{f.name}"
            kind = meta.get("kind", "float")
            if kind == "bool":
                if not isinstance(value, bool):
                    raise ValueError(f"{name}={value!r} is not a switch; allowed True or False")
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{name}={value!r} is not a number; allowed {allowed_range(meta)}")
            if kind == "int" and not isinstance(value, int):
                raise ValueError(
                    f"{name}={value!r} is not a whole number; allowed {allowed_range(meta)}"
                )
            ok = math.isfinite(value)
            ok = ok and (meta["gt"] is None or value > meta["gt"])
            ok = ok and (meta["ge"] is None or value >= meta["ge"])
            ok = ok and (meta["lt"] is None or value < meta["lt"])
            ok = ok and (meta["le"] is None or value <= meta["le"])
            if not ok:
                raise ValueError(
                    f"{name}={value!r} is outside the allowed range {allowed_range(meta)} "
                    f"[{meta['unit']}]"
                )


@dataclass(frozen=True)
class ParameterRow:
    name: str
    value: float
    unit: str
    source: str
    allowed: str
    doc: str


def iter_parameters(params: Parameters, prefix: str) -> Iterator[ParameterRow]:
    """Every numeric parameter with its dotted name (``prefix.component.field``)."""
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        name = f"{prefix}.{f.name}"
        if isinstance(value, Parameters):
            yield from iter_parameters(value, name)
        elif "unit" in f.metadata:
            meta = f.metadata
            yield ParameterRow(
                name, float(value), meta["unit"], meta["source"], allowed_range(meta), meta["doc"]
            )


def replace_dotted(params: Parameters, path: list[str], value: float, full_name: str) -> Parameters:
    """A copy of ``params`` with the field at ``path`` replaced (validated again)."""
    names = {f.name: f for f in dataclasses.fields(params)}
    head = path[0]
    if head not in names:
        allowed = ", ".join(sorted(names))
        raise KeyError(f"unknown parameter {full_name!r}: {type(params).__name__} has {allowed}")
    current = getattr(params, head)
    if isinstance(current, Parameters):
        if len(path) == 1:
            raise KeyError(f"{full_name!r} names a group, not a parameter")
        return dataclasses.replace(
            params, **{head: replace_dotted(current, path[1:], value, full_name)}
        )
    if len(path) != 1:
        raise KeyError(f"unknown parameter {full_name!r}")
    return dataclasses.replace(params, **{head: coerce(names[head].metadata, value, full_name)})


#: A parameter file (a scenario, a log map, an identified model) is a few kB; a larger one is
#: not one.
MAX_TOML_BYTES = 1_000_000


class ParameterFileError(ValueError):
    """A parameter file that cannot be one: not a regular file, too large, nested too deeply."""


def read_toml(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """The tables of the TOML file at ``path`` (``what`` names it in errors). Refused with a
    :class:`ParameterFileError` before reading: a FIFO or a device (reading would block), a
    directory, a file over :data:`MAX_TOML_BYTES`; after: nesting too deep for the parser.
    OSError, UnicodeDecodeError and ``tomllib.TOMLDecodeError`` pass to the caller."""
    p = Path(path)
    if p.exists() and not p.is_file():
        raise ParameterFileError(f"{what} {str(p)!r} is not a regular file")
    if p.exists() and p.stat().st_size > MAX_TOML_BYTES:
        raise ParameterFileError(
            f"{what} {str(p)!r} is {p.stat().st_size} bytes; a parameter file is at most "
            f"{MAX_TOML_BYTES} bytes"
        )
    text = p.read_text(encoding="utf-8")
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ParameterFileError(f"{what} {str(p)!r} is nested too deeply") from None
