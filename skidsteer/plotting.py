"""Figures a person would rather look at than numbers: Fig. 3-style runs (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from skidsteer.recording import read_recording  # noqa: E402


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
    ax[1].plot(t, b["dp_pa"] / 1e5, color="k", lw=1.0, label=r"$\Delta p$ truth")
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
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
