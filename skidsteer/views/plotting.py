"""Figures a person would rather look at than numbers: Fig. 3-style runs (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

from skidsteer.records.atomic import atomic_target

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from skidsteer.records.recording import read_recording  # noqa: E402


def plot_recording(path: str | Path, out: str | Path, title: str | None = None) -> Path:
    """p_A, p_B, dp (and its prediction), v, V and V_d, quadrant over time (paper Fig. 3)."""
    rec = read_recording(path)
    b = rec.boom
    t = b["t_s"]
    fig, ax = plt.subplots(
        5, 1, figsize=(8, 9), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1.5, 1.5, 1]}
    )
    ax[0].plot(t, b["p_a_pa"] / 1e5, label="$p_A$")
    ax[0].plot(t, b["p_b_pa"] / 1e5, label="$p_B$")
    ax[0].set_ylabel("pressure [bar]")
    ax[0].legend(loc="upper right")
    measured = (
        '"truth": false' in rec.metadata.get("truth", "") or rec.metadata.get("truth") == "false"
    )
    dp_label = r"$\Delta p$ measured (no truth)" if measured else r"$\Delta p$ truth"
    ax[1].plot(t, b["dp_pa"] / 1e5, color="k", lw=1.0, label=dp_label)
    if rec.observer is not None:
        o = rec.observer
        h = float(o["horizon_s"][0]) if o["horizon_s"].size else 0.0
        ax[1].plot(
            o["t_s"] + h,
            o["dp_pred_pa"] / 1e5,
            color="tab:red",
            lw=1.0,
            label=rf"$\bar{{\Delta p}}$ predicted, plotted at $t$ + {h * 1e3:.0f} ms",
        )
        ax[1].plot(
            o["t_s"],
            o["dp_pred_pa"] / 1e5,
            color="tab:red",
            lw=0.8,
            ls=":",
            label="predicted, at issue time",
        )
        alarms = o["t_s"][o["alarm"].astype(bool)]
        if alarms.size:
            ax[1].plot(alarms, np.zeros_like(alarms), "v", color="tab:red", ms=4, label="alarm")
    ax[1].axhline(0.0, color="0.6", lw=0.6)
    ax[1].set_ylabel(r"$\Delta p = p_A - p_B$ [bar]")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].plot(t, b["v_mps"], color="tab:green")
    ax[2].set_ylabel("v [m/s]")
    ax[3].plot(t, b["disp_m3"] * 1e6, label="V")
    ax[3].plot(t, b["disp_cmd_m3"] * 1e6, ls="--", label="$V_d$")
    ax[3].set_ylabel("V [cm$^3$/rev]")
    ax[3].legend(loc="upper right")
    ax[4].step(t, b["quadrant"], where="post", color="tab:purple")
    ax[4].set_yticks([1, 2, 3, 4], ["I", "II", "III", "IV"])
    ax[4].set_ylabel("quadrant")
    ax[4].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, lw=0.3)
    meta = rec.metadata
    name = meta.get("name", Path(path).stem)
    payload = meta.get("payload_kg", "?")
    fig.suptitle(title or f"{name}, payload {payload} kg")
    fig.tight_layout()
    out = Path(out)
    with atomic_target(out) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return out


def plot_control_comparison(runs: dict[float, dict[str, object]], out: str | Path) -> Path:
    """Baseline against predictive control: v with the delayed demand, dp, quadrant; one
    column per payload (``runs[payload][controller]`` are :class:`Run` objects)."""
    payloads = list(runs)
    fig, ax = plt.subplots(
        3,
        len(payloads),
        figsize=(4 * len(payloads), 5.2),
        sharex=True,
        squeeze=False,
        gridspec_kw={"height_ratios": [1.3, 1.1, 1]},
    )
    for j, payload in enumerate(payloads):
        run = None
        for name, run in runs[payload].items():
            b = run.boom
            t = b["t_s"]
            ax[0, j].plot(t, b["v_mps"], lw=1.0, label=name)
            ax[1, j].plot(t, b["dp_pa"] / 1e5, lw=1.0)
            ax[2, j].step(t, b["quadrant"], lw=1.0, where="post")
        p = run.params.hydraulics
        v_full = p.pump.speed_rev_s * p.pump.displacement_max_m3 / p.cylinder.piston_area_m2
        delay = run.params.control.reference_delay_s
        demand = np.interp(t - delay, t, b["operator_cmd"]) * v_full
        ax[0, j].plot(t, demand, "k:", lw=0.8, label="demand (delayed)")
        ax[0, j].set_title(f"{run.scenario.name}, {payload:g} kg", fontsize=10)
        ax[0, j].legend(fontsize=7)
        ax[1, j].axhline(0.0, color="0.7", lw=0.8)
        ax[2, j].set_yticks([1, 2, 3, 4], ["I", "II", "III", "IV"])
        ax[2, j].set_xlabel("time [s]")
        for a in ax[:, j]:
            a.grid(alpha=0.3)
    ax[0, 0].set_ylabel("v [m/s]")
    ax[1, 0].set_ylabel("dp [bar]")
    ax[2, 0].set_ylabel("quadrant")
    fig.tight_layout()
    out = Path(out)
    with atomic_target(out) as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)
    return out
