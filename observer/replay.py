"""The observer over a whole recording: the streaming step (:class:`PredictiveObserver`,
Eq. 19-23) sample by sample, and its debounced alarm (:mod:`observer.alarms`).

It sits above both: the alarm reads the observer's kernels, and this replay uses the two.
"""

from __future__ import annotations

import numpy as np

from hydraulics.circuit import HydraulicParams
from observer.alarms import observer_alarm
from observer.predictive import KinematicSchedule, ObserverParams, PredictiveObserver


def replay(
    hydraulics: HydraulicParams,
    params: ObserverParams,
    t_s: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    x_m: np.ndarray | None = None,
    schedule: KinematicSchedule | None = None,
    sigma_pa: tuple[float, float] = (0.0, 0.0),
) -> dict[str, np.ndarray]:
    """Batch form over a whole recording sampled at T: y (N, 3), u (N,) applied V_d.

    The future inputs are read from ``u`` itself (as the delayed reference makes them known).
    Returns t_s, dp_hat_pa, dp_pred_pa, load_force_hat_n, alarm (the debounced alarm of
    :mod:`observer.alarms`, its prediction noise ``sigma_pa``), with the prediction for
    t_s + horizon at row k.
    """
    obs = PredictiveObserver(hydraulics, params, schedule)
    n = obs.n
    N = len(t_s)
    u_list = np.asarray(u, dtype=float).tolist()
    u_pad = u_list + [u_list[-1] if N else 0.0] * n
    rows = np.asarray(y, dtype=float).reshape(N, 3).tolist()
    xs = [None] * N if x_m is None else np.asarray(x_m, dtype=float).tolist()
    update = obs.update_floats
    pred, dp_hat, load = [], [], []
    # The streaming step itself, on floats: the same numbers as update() sample by sample.
    for k in range(N):
        y0, y1, y2 = rows[k]
        p = update(y0, y1, y2, u_pad[k], u_pad[k + 1 : k + n], xs[k])
        pred.append(p)
        dp_hat.append(obs.dp_hat_pa)
        load.append(obs.load_hat_n)
    y_arr = np.asarray(y, dtype=float).reshape(N, 3)
    pred_arr = np.array(pred, dtype=float)
    return {
        "t_s": np.asarray(t_s, dtype=float),
        "dp_hat_pa": np.array(dp_hat, dtype=float),
        "dp_pred_pa": pred_arr,
        "load_force_hat_n": np.array(load, dtype=float),
        "alarm": observer_alarm(params, y_arr[:, 1] - y_arr[:, 2], pred_arr, sigma_pa),
    }
