"""Every recorded signal, declared once.

A run's columns, the recording's protobuf messages, the CSV export, the viewer's plot
entities and the score's inputs are all derived from :data:`SIGNALS`: a new signal is one
row here (and the code that computes it). Two channels:

- ``boom``: ``/boom/state``, one row per plant step (the multibody truth and the circuit);
- ``observer``: ``/observer/state``, one row per control sample (what the observer and the
  alarms computed from the measured signals).

Within a channel, the order of the rows is the protobuf field-number order (1, 2, ...): append
new signals at the end of their channel so that older recordings stay readable.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

Channel = Literal["boom", "observer"]
FieldKind = Literal["double", "int32", "bool"]

BAR = 1e-5  # display scales: Pa -> bar, N -> kN, m^3 -> cm^3, m^3/s -> l/min
KN = 1e-3
CM3 = 1e6
L_PER_MIN = 6e4


@dataclass(frozen=True)
class Plot:
    """Where a signal appears in the viewer: a plot entity, its legend label and colour.
    ``at_target`` plots an observer row at t + horizon_s (the time its prediction is for)."""

    entity: str
    label: str
    color: str
    at_target: bool = False


@dataclass(frozen=True)
class Signal:
    """One recorded signal: its name (the SI unit in the name), SI unit, channel, field kind,
    a description, and how it is displayed (scale to ``display_unit``, the plots it is in).
    ``predictor`` groups a prediction and its alarm for scoring."""

    name: str
    unit: str
    channel: Channel
    kind: FieldKind
    description: str
    display_scale: float = 1.0
    display_unit: str = ""
    plots: tuple[Plot, ...] = ()
    predictor: str = ""


def _boom(name: str, unit: str, description: str, kind: FieldKind = "double", **kw: Any) -> Signal:
    return Signal(name, unit, "boom", kind, description, **kw)


def _obs(name: str, unit: str, description: str, kind: FieldKind = "double", **kw: Any) -> Signal:
    return Signal(name, unit, "observer", kind, description, **kw)


SIGNALS: tuple[Signal, ...] = (
    _boom("t_s", "s", "time of the plant step"),
    _boom(
        "phi_rad",
        "rad",
        "boom angle",
        display_scale=180.0 / 3.141592653589793,
        display_unit="deg",
        plots=(Plot("plots/phi", "phi", "orange"),),
    ),
    _boom(
        "x_m",
        "m",
        "cylinder extension from fully retracted",
        display_unit="m",
        plots=(Plot("plots/extension", "x extension", "blue"),),
    ),
    _boom(
        "v_mps",
        "m/s",
        "cylinder velocity (extending > 0)",
        display_unit="m/s",
        plots=(Plot("plots/velocity", "v", "green"),),
    ),
    _boom(
        "p_a_pa",
        "Pa",
        "piston-side (A) chamber pressure",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/pressure", "p_A truth", "blue"),),
    ),
    _boom(
        "p_b_pa",
        "Pa",
        "rod-side (B) chamber pressure",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/pressure", "p_B truth", "orange"),),
    ),
    _boom(
        "dp_pa",
        "Pa",
        "dp = p_A - p_B, whose sign is the pump's quadrant",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/dp/truth", "dp truth", "white"),),
    ),
    _boom(
        "p_charge_pa",
        "Pa",
        "charge (low-pressure) line pressure",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/pressure", "p_charge truth", "grey"),),
    ),
    _boom(
        "disp_m3",
        "m^3/rev",
        "pump displacement V",
        display_scale=CM3,
        display_unit="cm^3/rev",
        plots=(Plot("plots/displacement", "V", "blue"),),
    ),
    _boom(
        "disp_cmd_m3",
        "m^3/rev",
        "displacement command V_d as applied",
        display_scale=CM3,
        display_unit="cm^3/rev",
        plots=(Plot("plots/displacement", "V_d command", "orange"),),
    ),
    _boom(
        "operator_cmd",
        "-",
        "joystick, -1 (lower) to 1 (raise)",
        display_unit="-",
        plots=(Plot("plots/command", "operator command", "cyan"),),
    ),
    _boom(
        "quadrant",
        "-",
        "pump operating quadrant 1-4 (sign of V and of dp)",
        kind="int32",
        plots=(Plot("plots/quadrant", "quadrant", "white"),),
    ),
    _boom(
        "load_force_n",
        "N",
        "gravity load on the cylinder, F_L (multibody truth)",
        display_scale=KN,
        display_unit="kN",
        plots=(Plot("plots/load_force/truth", "F_L truth", "white"),),
    ),
    _boom(
        "m_eq_kg",
        "kg",
        "equivalent mass at the cylinder, m_eq(phi)",
        display_unit="kg",
        plots=(Plot("plots/m_eq", "m_eq", "purple"),),
    ),
    _boom(
        "friction_n",
        "N",
        "seal friction force",
        display_unit="N",
        plots=(Plot("plots/friction", "seal friction", "brown"),),
    ),
    _boom(
        "cylinder_force_n",
        "N",
        "cylinder force on the boom (pressures less friction)",
        display_scale=KN,
        display_unit="kN",
        plots=(Plot("plots/load_force/truth", "cylinder force", "blue"),),
    ),
    _boom(
        "charge_flow_m3_s",
        "m^3/s",
        "flow out of the charge line into the loop (make-up)",
        display_scale=L_PER_MIN,
        display_unit="l/min",
        plots=(Plot("plots/charge_flow", "charge flow", "cyan"),),
    ),
    _boom(
        "frame_heave_m",
        "m",
        "frame heave at the pitch axis from the undeflected tyres (up > 0)",
        display_scale=1e3,
        display_unit="mm",
        plots=(Plot("plots/frame/heave", "heave", "green"),),
    ),
    _boom(
        "frame_pitch_rad",
        "rad",
        "frame pitch on the tyres (nose up > 0)",
        display_scale=180.0 / 3.141592653589793,
        display_unit="deg",
        plots=(Plot("plots/frame/pitch", "pitch", "orange"),),
    ),
    _boom(
        "tyre_fl_force_n",
        "N",
        "front-left tyre's ground force (0: lifted off)",
        display_scale=KN,
        display_unit="kN",
        plots=(Plot("plots/wheel_loads", "front left", "red"),),
    ),
    _boom(
        "tyre_fr_force_n",
        "N",
        "front-right tyre's ground force (0: lifted off)",
        display_scale=KN,
        display_unit="kN",
        plots=(Plot("plots/wheel_loads", "front right", "orange"),),
    ),
    _boom(
        "tyre_rl_force_n",
        "N",
        "rear-left tyre's ground force (0: lifted off)",
        display_scale=KN,
        display_unit="kN",
        plots=(Plot("plots/wheel_loads", "rear left", "blue"),),
    ),
    _boom(
        "tyre_rr_force_n",
        "N",
        "rear-right tyre's ground force (0: lifted off)",
        display_scale=KN,
        display_unit="kN",
        plots=(Plot("plots/wheel_loads", "rear right", "cyan"),),
    ),
    _obs("t_s", "s", "time of the control sample"),
    _obs(
        "dp_hat_pa",
        "Pa",
        "observer's estimate of dp now",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/dp/observer", "dp est.", "green"),),
    ),
    _obs(
        "dp_pred_pa",
        "Pa",
        "observer's prediction of dp one horizon ahead (Eq. 19-23)",
        display_scale=BAR,
        display_unit="bar",
        plots=(
            Plot("plots/dp/observer", "dp pred. @t", "red"),
            Plot("plots/dp/predicted_at_target", "dp pred. @t+h", "purple", at_target=True),
        ),
        predictor="observer",
    ),
    _obs("horizon_s", "s", "prediction horizon n T"),
    _obs(
        "load_force_hat_n",
        "N",
        "observer's load-force estimate",
        display_scale=KN,
        display_unit="kN",
        plots=(Plot("plots/load_force/estimate", "F_L estimate", "red"),),
    ),
    _obs(
        "alarm",
        "-",
        "the observer's debounced, noise-aware alarm: a pump-mode switch is coming",
        kind="bool",
        predictor="observer",
    ),
    _obs(
        "dp_pred_held_input_pa",
        "Pa",
        "the observer's prediction with the present input held over the horizon (RMS baseline)",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/dp/baselines", "dp pred. input held @t", "brown"),),
    ),
    _obs(
        "dp_pred_ramped_input_pa",
        "Pa",
        "the observer's prediction with the last two inputs extrapolated (RMS baseline)",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/dp/baselines", "dp pred. input ramped @t", "pink"),),
    ),
    _obs(
        "dp_pred_sigma_pa",
        "Pa",
        "standard deviation of dp_pred from the sensors' noise, through the observer's model",
        display_scale=BAR,
        display_unit="bar",
    ),
    _obs(
        "disp_meas_m3",
        "m^3/rev",
        "pump displacement V as measured (the observer's y_1)",
        display_scale=CM3,
        display_unit="cm^3/rev",
    ),
    _obs(
        "p_a_meas_pa",
        "Pa",
        "p_A as measured (the observer's y_2)",
        display_scale=BAR,
        display_unit="bar",
    ),
    _obs(
        "p_b_meas_pa",
        "Pa",
        "p_B as measured (the observer's y_3)",
        display_scale=BAR,
        display_unit="bar",
    ),
    _obs(
        "dp_meas_pa",
        "Pa",
        "p_A - p_B as measured: what every alarm compares its prediction with",
        display_scale=BAR,
        display_unit="bar",
        plots=(Plot("plots/dp/measured", "dp measured", "grey"),),
    ),
    _obs("x_meas_m", "m", "cylinder extension as measured", display_unit="m"),
    _obs(
        "disp_applied_m3",
        "m^3/rev",
        "displacement command V_d applied from this sample on (the observer's u)",
        display_scale=CM3,
        display_unit="cm^3/rev",
    ),
)

#: The bodies whose poses go to ``/tf`` (foxglove.FrameTransforms, child frame = body name).
TF_BODIES = ("boom", "bucket", "payload", "frame")


def channel(name: Channel, table: Sequence[Signal] = SIGNALS) -> tuple[Signal, ...]:
    """The signals of one channel, in field-number order."""
    return tuple(s for s in table if s.channel == name)


def names(name: Channel, table: Sequence[Signal] = SIGNALS) -> tuple[str, ...]:
    """The column names of one channel, in field-number order."""
    return tuple(s.name for s in channel(name, table))


def csv_columns(
    present: Iterable[str], name: Channel, table: Sequence[Signal] = SIGNALS
) -> list[str]:
    """The CSV export's columns of one channel: the table's signals that ``present`` holds, in
    the table's order, then any others a newer file carries (each name has its SI unit)."""
    have = list(present)
    known = [n for n in names(name, table) if n in have]
    return known + [n for n in have if n not in known]


def csv_header(name: Channel, table: Sequence[Signal] = SIGNALS) -> str:
    """The CSV export's header line of a channel with every signal of ``table``."""
    return ",".join(csv_columns(names(name, table), name, table))


def predictors(table: Sequence[Signal] = SIGNALS) -> dict[str, tuple[str, str]]:
    """Each scored predictor's (prediction, alarm) signal names, the observer first."""
    out: dict[str, list[str]] = {}
    for s in table:
        if s.predictor:
            pair = out.setdefault(s.predictor, ["", ""])
            pair[1 if s.kind == "bool" else 0] = s.name
    return {k: (pred, alarm) for k, (pred, alarm) in out.items()}
