"""Scenarios: what the operator does, with which payload, for how long, from which pose.

Built-in scenarios are registered by name (dm_control-style decorator); users write TOML files:

.. code-block:: toml

    name = "my-lowering"
    description = "lower from raised with a 0.3 s ramp"
    payload_kg = 100.0
    duration_s = 3.0
    start_fraction = 0.95            # boom start: 0 fully lowered .. 1 fully raised
    joystick = [[0.0, 0.0], [0.3, 0.0], [0.6, -1.0], [2.0, -1.0], [2.3, 0.0]]
    controller = "baseline"          # optional
    sensors = "realistic"            # optional: a sensor preset (ideal, realistic)
    [overrides]                      # optional, dotted names from `skidsteer params`
    "hydraulics.pump.tau_s" = 0.025
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydraulics.parameters import ParameterFileError, read_toml
from skidsteer.machine.multibody import validate_payload_kg
from skidsteer.run.operator import JoystickProfile

CONTROLLERS = ("baseline", "predictive")


def is_controller_spec(value: object) -> bool:
    """Whether ``value`` names a controller: a built-in, ``module:Name`` (resolved when the
    run starts, :func:`skidsteer.run.controller.resolve`), or an object of the interface
    (one with ``command_m3``)."""
    if not isinstance(value, str):
        return callable(getattr(value, "command_m3", None))
    if value in CONTROLLERS:
        return True
    module, sep, attr = value.partition(":")
    return bool(sep and all(p.isidentifier() for p in module.split(".")) and attr.isidentifier())


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    joystick: JoystickProfile
    duration_s: float
    payload_kg: float = 0.0
    start_fraction: float = 0.05
    overrides: dict[str, float] = field(default_factory=dict)
    #: "baseline", "predictive", "module:Name" or a controller object (the interface of
    #: :mod:`skidsteer.run.controller`)
    controller: Any = "baseline"
    #: Ramp time to full joystick for the built-ins that have one (``--set scenario.ramp_s=``).
    ramp_s: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.duration_s) or not 0.0 < self.duration_s <= 600.0:
            raise ValueError(
                f"scenario {self.name!r}: duration_s={self.duration_s!r} outside (0, 600] s"
            )
        if not 0.0 <= self.start_fraction <= 1.0:
            raise ValueError(
                f"scenario {self.name!r}: start_fraction={self.start_fraction!r} outside [0, 1]"
            )
        if not is_controller_spec(self.controller):
            raise ValueError(
                f"scenario {self.name!r}: controller={self.controller!r}; allowed: "
                + ", ".join(CONTROLLERS)
                + ", module:Name"
            )
        validate_payload_kg(self.payload_kg)


_BUILDERS: dict[str, Callable[..., Scenario]] = {}


def register(name: str) -> Callable[[Callable[..., Scenario]], Callable[..., Scenario]]:
    def deco(fn: Callable[..., Scenario]) -> Callable[..., Scenario]:
        _BUILDERS[name] = fn
        return fn

    return deco


def names() -> list[str]:
    """The built-in scenarios' names, sorted (``skidsteer scenarios`` lists them)."""
    return sorted(_BUILDERS)


def builtin(name: str, ramp_s: float | None = None) -> Scenario:
    if name not in _BUILDERS:
        raise ValueError(
            f"unknown scenario {name!r}; allowed: {', '.join(names())} or a .toml file"
        )
    if ramp_s is None:
        return _BUILDERS[name]()
    with_ramp = [n for n, b in _BUILDERS.items() if "ramp_s" in inspect.signature(b).parameters]
    if name not in with_ramp:
        raise ValueError(
            f"scenario {name!r} has no joystick ramp; scenario.ramp_s applies to: "
            f"{', '.join(with_ramp)}"
        )
    if not math.isfinite(ramp_s) or not 0.01 <= ramp_s <= 5.0:
        raise ValueError(f"scenario.ramp_s={ramp_s!r} is outside the allowed range [0.01, 5] s")
    return _BUILDERS[name](ramp_s=ramp_s)


@register("lower-fast")
def lower_fast(ramp_s: float = 0.5) -> Scenario:
    """From raised, full-speed lowering (paper Fig. 3). DESIGN section 4: a 0.5 s ramp makes the
    empty bucket oscillate between quadrants III and IV while 400 kg and more stays in IV;
    0.15 s forces even loaded runs into III."""
    t0, hold = 0.3, 1.3
    pts = [
        [0.0, 0.0],
        [t0, 0.0],
        [t0 + ramp_s, -1.0],
        [t0 + ramp_s + hold, -1.0],
        [t0 + ramp_s + hold + 0.3, 0.0],
    ]
    return Scenario(
        "lower-fast",
        "from raised, ramp to full-speed lowering, then stop",
        JoystickProfile.from_points(pts),
        duration_s=t0 + ramp_s + hold + 0.9,
        start_fraction=0.95,
        ramp_s=ramp_s,
    )


@register("raise-lower")
def raise_lower(ramp_s: float = 0.5) -> Scenario:
    """The duty cycle of the paper's Fig. 6: raise the boom, pause, then lower it quickly."""
    pts = [
        [0.0, 0.0],
        [0.3, 0.0],
        [0.8, 1.0],
        [3.0, 1.0],
        [3.3, 0.0],
        [3.8, 0.0],
        [3.8 + ramp_s, -1.0],
        [5.1 + ramp_s, -1.0],
        [5.4 + ramp_s, 0.0],
    ]
    return Scenario(
        "raise-lower",
        "raise from lowered, pause, lower fast (paper Fig. 6)",
        JoystickProfile.from_points(pts),
        duration_s=6.0 + ramp_s,
        start_fraction=0.05,
        ramp_s=ramp_s,
    )


@register("hold")
def hold() -> Scenario:
    """Zero command at mid-lift: the circuit holds the load (leakage lets it creep)."""
    return Scenario(
        "hold",
        "joystick at rest, boom at mid-lift",
        JoystickProfile.from_points([[0.0, 0.0]]),
        duration_s=2.0,
        start_fraction=0.5,
    )


@register("lift-slow")
def lift_slow(ramp_s: float = 1.0) -> Scenario:
    """Slow lifting at 30 % joystick (quadrant I throughout)."""
    pts = [[0.0, 0.0], [0.3, 0.0], [0.3 + ramp_s, 0.3], [3.3 + ramp_s, 0.3], [3.8 + ramp_s, 0.0]]
    return Scenario(
        "lift-slow",
        "lift from lowered at 30 % joystick",
        JoystickProfile.from_points(pts),
        duration_s=4.3 + ramp_s,
        start_fraction=0.05,
        ramp_s=ramp_s,
    )


@register("lift-lower")
def lift_lower() -> Scenario:
    """A smooth lift-and-lower cycle with 400 kg that never leaves I and IV: the reference for
    timestep convergence (benchmarks/convergence.py, tests/test_hydraulics.py)."""
    pts = [
        [0, 0],
        [0.2, 0],
        [1.2, 0.6],
        [2.2, 0.6],
        [2.7, 0],
        [3.0, 0],
        [4.0, -0.5],
        [5.0, -0.5],
        [5.5, 0],
    ]
    return Scenario(
        "lift-lower",
        "lift and lower 400 kg at 50-60 % joystick",
        JoystickProfile.from_points(pts),
        duration_s=6.0,
        payload_kg=400.0,
        start_fraction=0.1,
    )


@register("lower-slow")
def lower_slow(ramp_s: float = 1.0) -> Scenario:
    """Empty-bucket lowering at 40 % joystick, slow enough never to leave quadrant IV."""
    pts = [[0.0, 0.0], [0.3, 0.0], [0.3 + ramp_s, -0.4], [2.8 + ramp_s, -0.4], [3.3 + ramp_s, 0.0]]
    return Scenario(
        "lower-slow",
        "lower from raised at 40 % joystick (no quadrant switch)",
        JoystickProfile.from_points(pts),
        duration_s=3.8 + ramp_s,
        start_fraction=0.95,
        ramp_s=ramp_s,
    )


# What operators do beyond the ramps above: a step, a reversal, a wave, a stop and restart,
# and the top end stop. Full joystick is the pump's full displacement: about 0.2 m/s of the
# cylinders' 0.63 m stroke, so each lowering below stays clear of the bottom stop.


@register("lower-step")
def lower_step(ramp_s: float = 0.01) -> Scenario:
    """From raised, the joystick thrown to full lowering (a 10 ms flick: two control samples),
    held, then let go at once."""
    t0, hold = 0.3, 1.3
    pts = [
        [0.0, 0.0],
        [t0, 0.0],
        [t0 + ramp_s, -1.0],
        [t0 + ramp_s + hold, -1.0],
        [t0 + 2.0 * ramp_s + hold, 0.0],
    ]
    return Scenario(
        "lower-step",
        "from raised, joystick thrown to full lowering, held, let go",
        JoystickProfile.from_points(pts),
        duration_s=t0 + 2.0 * ramp_s + hold + 0.6,
        start_fraction=0.95,
        ramp_s=ramp_s,
    )


@register("lift-reverse")
def lift_reverse(ramp_s: float = 0.02) -> Scenario:
    """From mid-lift, full lifting, then the joystick thrown straight through to full lowering
    (in ``ramp_s``) and held: the pump goes from quadrant I to lowering with no pause."""
    pts = [
        [0.0, 0.0],
        [0.3, 0.0],
        [0.6, 1.0],
        [1.1, 1.0],
        [1.1 + ramp_s, -1.0],
        [2.4 + ramp_s, -1.0],
        [2.7 + ramp_s, 0.0],
    ]
    return Scenario(
        "lift-reverse",
        "from mid-lift, full lift, joystick thrown to full lowering, held",
        JoystickProfile.from_points(pts),
        duration_s=3.2 + ramp_s,
        start_fraction=0.5,
        ramp_s=ramp_s,
    )


@register("lower-wave")
def lower_wave() -> Scenario:
    """From raised, a lowering with the joystick rocked between 20 % and full at 1 Hz for 3 s
    (breakpoints every 20 ms of -0.6 - 0.4 sin(2 pi t)), as an operator feathering a load down."""
    t_on, t_end, step = 0.5, 3.5, 0.02
    pts = [[0.0, 0.0], [0.3, 0.0]]
    for i in range(int(round((t_end - t_on) / step)) + 1):
        t = t_on + i * step
        pts.append([t, -0.6 - 0.4 * math.sin(2.0 * math.pi * (t - t_on))])
    pts.append([t_end + 0.3, 0.0])
    return Scenario(
        "lower-wave",
        "from raised, lowering with the joystick rocked 20-100 % at 1 Hz",
        JoystickProfile.from_points(pts),
        duration_s=t_end + 0.8,
        start_fraction=0.95,
    )


@register("lower-stop-restart")
def lower_stop_restart(ramp_s: float = 0.3) -> Scenario:
    """From raised, full-speed lowering, stopped half-way (0.2 s back to rest), a 0.5 s pause,
    then full-speed lowering again."""
    pts = [
        [0.0, 0.0],
        [0.3, 0.0],
        [0.3 + ramp_s, -1.0],
        [1.3, -1.0],
        [1.5, 0.0],
        [2.0, 0.0],
        [2.0 + ramp_s, -1.0],
        [3.0, -1.0],
        [3.3, 0.0],
    ]
    return Scenario(
        "lower-stop-restart",
        "from raised, lower fast, stop half-way, pause, lower fast again",
        JoystickProfile.from_points(pts),
        duration_s=3.8,
        start_fraction=0.95,
        ramp_s=ramp_s,
    )


@register("top-stop-lower")
def top_stop_lower(ramp_s: float = 0.3) -> Scenario:
    """From high, full lifting into the top end stop (reached at about 1 s), the joystick held
    there for some 0.6 s, then pulled through to full lowering in ``ramp_s`` and held."""
    t_rev = 1.6
    pts = [
        [0.0, 0.0],
        [0.3, 0.0],
        [0.6, 1.0],
        [t_rev, 1.0],
        [t_rev + ramp_s, -1.0],
        [3.2, -1.0],
        [3.5, 0.0],
    ]
    return Scenario(
        "top-stop-lower",
        "from high, lift into the top end stop, hold against it, then lower fast",
        JoystickProfile.from_points(pts),
        duration_s=4.0,
        start_fraction=0.85,
        ramp_s=ramp_s,
    )


#: The operator scenarios (a step, a reversal, a wave, a stop and restart, an end stop):
#: what tests, ``skidsteer compare`` and the operator tables run over.
OPERATOR_SCENARIOS = (
    "lower-step",
    "lift-reverse",
    "lower-wave",
    "lower-stop-restart",
    "top-stop-lower",
)


_TOML_KEYS = {
    "name",
    "description",
    "payload_kg",
    "duration_s",
    "start_fraction",
    "joystick",
    "overrides",
    "controller",
    "sensors",
}


_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


def load_toml(path: str | Path) -> Scenario:
    """Read a scenario file; any problem raises ValueError naming the file and the key."""
    path = Path(path)
    try:
        raw = read_toml(path, "scenario file")
    except ParameterFileError:
        raise
    except FileNotFoundError:
        raise ValueError(f"scenario file {str(path)!r} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"scenario file {str(path)!r} is not valid TOML: {exc}") from None
    unknown = set(raw) - _TOML_KEYS
    if unknown:
        raise ValueError(
            f"scenario file {str(path)!r}: unknown key(s) {sorted(unknown)}; allowed: "
            + ", ".join(sorted(_TOML_KEYS))
        )
    for key in ("duration_s", "joystick"):
        if key not in raw:
            raise ValueError(f"scenario file {str(path)!r}: missing key {key!r}")
    overrides = raw.get("overrides", {})
    if not isinstance(overrides, dict):
        raise ValueError(f"scenario file {str(path)!r}: [overrides] must be a table")
    name = str(raw.get("name", path.stem))
    if not _NAME.fullmatch(name):
        # the name becomes the default recording's file name: no paths, no dots
        raise ValueError(
            f"scenario file {str(path)!r}: name={name!r}; a name is letters, digits, '-' and "
            "'_' only (1-64 characters)"
        )

    def number(key: str, value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"scenario file {str(path)!r}: {key}={value!r} is not a number")
        return float(value)

    numbers = {
        key: number(key, raw[key])
        for key in ("duration_s", "payload_kg", "start_fraction")
        if key in raw
    }
    values = {f"overrides.{k}": number(f"overrides.{k}", v) for k, v in overrides.items()}
    if "sensors" in raw:
        from skidsteer.run.sensors import sensor_overrides

        try:
            preset = sensor_overrides(raw["sensors"])
        except ValueError as exc:
            raise ValueError(f"scenario file {str(path)!r}: {exc}") from None
        # the preset first: a file's own [overrides] of sensors.* win
        values = {**{f"overrides.{k}": v for k, v in preset.items()}, **values}
    try:
        return Scenario(
            name=name,
            description=str(raw.get("description", "")),
            joystick=JoystickProfile.from_points(raw["joystick"]),
            duration_s=numbers["duration_s"],
            payload_kg=numbers.get("payload_kg", 0.0),
            start_fraction=numbers.get("start_fraction", 0.05),
            overrides={k.removeprefix("overrides."): v for k, v in values.items()},
            controller=str(raw.get("controller", "baseline")),
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"scenario file {str(path)!r}: {exc}") from None


def resolve(name_or_path: str, ramp_s: float | None = None) -> Scenario:
    """A built-in by name, or a TOML file by path."""
    if name_or_path.endswith(".toml"):
        sc = load_toml(name_or_path)
        if ramp_s is not None:
            raise ValueError("scenario.ramp_s applies to built-in scenarios only")
        return sc
    return builtin(name_or_path, ramp_s)


def with_payload(sc: Scenario, payload_kg: float) -> Scenario:
    return dataclasses.replace(sc, payload_kg=validate_payload_kg(payload_kg))
