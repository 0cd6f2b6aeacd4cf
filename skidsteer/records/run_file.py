"""From a :class:`~skidsteer.run.simulation.Run` to its MCAP recording, and back to arrays."""

from __future__ import annotations

import functools
import json
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from skidsteer.records.recording import read_recording, write_recording
from skidsteer.run.params import RunParams
from skidsteer.run.simulation import Run

VERSIONED_PACKAGES = ("skidsteer-dc", "mujoco", "numpy", "scipy", "mcap", "protobuf")


@functools.cache
def _versions() -> tuple[tuple[str, str], ...]:
    out = []
    for name in VERSIONED_PACKAGES:
        try:
            out.append((name, importlib_metadata.version(name)))
        except importlib_metadata.PackageNotFoundError:
            out.append((name, "not installed"))
    return tuple(out)


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape a recording (read once per process)."""
    return dict(_versions())


def run_metadata(run: Run) -> dict[str, Any]:
    """Everything needed to reproduce the run: scenario, payload, seed, every parameter."""
    sc = run.scenario
    return {
        "name": sc.name,
        "description": sc.description,
        "payload_kg": sc.payload_kg,
        "seed": run.seed,
        "duration_s": sc.duration_s,
        "start_fraction": sc.start_fraction,
        "ramp_s": sc.ramp_s,
        "controller": run.extra.get("controller", sc.controller),
        "joystick": sc.joystick.points(),
        "overrides": dict(sorted(sc.overrides.items())),
        "plant_overrides": run.extra.get("plant_overrides", {}),
        "parameters": run.params.as_flat_dict(),
        "package_versions": package_versions(),
        "summary": {
            k: v for k, v in run.summary().items() if k not in ("wall_s", "real_time_factor")
        },
    }


def save_run(run: Run, path: str | Path) -> Path:
    """Write ``run`` to ``path`` (crash-safe, deterministic: no wall-clock value is written)."""
    attachments = {"skidsteer.xml": run.mjcf_xml().encode("utf-8")}
    return write_recording(
        path,
        boom=run.boom,
        observer=run.observer,
        tf=(run.tf_t_s, list(run.tf_bodies), run.tf_pos, run.tf_quat_wxyz),
        metadata=run_metadata(run),
        attachments=attachments,
    )


def load_metadata(path: str | Path) -> dict[str, Any]:
    """The ``scenario`` metadata of a recording with its JSON values decoded."""
    rec = read_recording(path)
    return decode_metadata(rec.metadata)


def decode_metadata(raw: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in raw.items():
        try:
            out[k] = json.loads(v)
        except (json.JSONDecodeError, TypeError):
            out[k] = v
    return out


def run_params_of(metadata: dict[str, Any]) -> RunParams:
    """The parameters a recording was made with (its metadata), as far as this version knows
    them; defaults for the rest."""
    import warnings

    known = RunParams().as_flat_dict()
    values = metadata.get("parameters") or {}
    if not isinstance(values, dict):
        warnings.warn("the recording's parameters are unreadable: defaults used", stacklevel=2)
        values = {}
    out = RunParams()
    for k in sorted(values):
        v = values[k]
        if k not in known or isinstance(v, bool) or not isinstance(v, int | float):
            continue  # a newer or older version's parameter
        try:
            out = out.with_override(k, float(v))
        except (KeyError, ValueError) as exc:
            warnings.warn(f"recording parameter {k}={v!r} ignored: {exc}", stacklevel=2)
    return out
