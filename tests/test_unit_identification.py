"""Identification's own lines, each against a value computed here from primary data: the
model it fits for a log at a known piston position (Eq. 7-8 at that position, Eq. 13-15,
Eq. 17), and the standard errors of a fit (the textbook s^2 (J^T J)^-1 and the
cluster-robust sandwich written out here, and a Monte Carlo of fits with known noise)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from hydraulics.charge import charge_capacitance
from hydraulics.circuit import HydraulicParams
from observer import identification as ident
from observer.linear_model import LinearModel

T_S = 0.005
# A parameter set away from the specification's (so a line that reads the specification
# instead of the fitted value shows).
VALUES = {
    "bulk_modulus_pa": 1.15e9,
    "m_eq_kg": 12.0e3,
    "c_v_n_s_m": 4.0e3,
    "tau_p_s": 0.031,
    "k_li_m3_s_pa": 2.5e-12,
}


def _log_at(positions_m: list[np.ndarray], p_a_pa: float, p_b_pa: float) -> ident.MeasuredLog:
    """A log of one window per entry of ``positions_m`` (the piston's x over that window)."""
    x = np.concatenate(positions_m)
    n = x.size
    return ident.MeasuredLog(
        t_s=T_S * np.arange(n),
        disp_m3=np.full(n, 5e-6),
        p_a_pa=np.full(n, p_a_pa),
        p_b_pa=np.full(n, p_b_pa),
        x_m=x,
        u_m3=np.full(n, 5e-6),
        sample_time_s=T_S,
    )


def _zoh_by_hand(hp: HydraulicParams, x_m: float, low_side: str) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of Eq. 17 for the state (V, v, p_A, p_B, x) and inputs (V_d, F_L), the chamber
    capacitances of Eq. 7-8 at piston position ``x_m`` (line volume plus the swept volume on
    each side) and the charge line's capacitance on the low side, by the matrix exponential
    of the augmented continuous system."""
    cyl, k = hp.cylinder, VALUES["bulk_modulus_pa"]
    bore_area = cyl.count * np.pi / 4.0 * cyl.bore_m**2
    alpha = 1.0 - (cyl.rod_m / cyl.bore_m) ** 2
    c_l = float(charge_capacitance(np.float64(hp.charge.relief_setting_pa), hp.charge, hp.fluid))
    c_a = (cyl.line_volume_m3 + bore_area * x_m) / k + (c_l if low_side == "a" else 0.0)
    c_b = (cyl.line_volume_m3 + alpha * bore_area * (cyl.stroke_m - x_m)) / k + (
        c_l if low_side == "b" else 0.0
    )
    m, c_v = VALUES["m_eq_kg"], VALUES["c_v_n_s_m"]
    tau, k_li, n = VALUES["tau_p_s"], VALUES["k_li_m3_s_pa"], hp.pump.speed_rev_s
    f = np.zeros((7, 7))  # (V, v, p_A, p_B, x | V_d, F_L)
    f[0, 0], f[0, 5] = -1.0 / tau, 1.0 / tau  # Eq. 9
    f[1, 1:4] = -c_v / m, bore_area / m, -alpha * bore_area / m  # Eq. 3
    f[1, 6] = -1.0 / m  # Eq. 15: the load force
    f[2, 0:4] = n / c_a, -bore_area / c_a, -k_li / c_a, k_li / c_a  # Eq. 5
    f[3, 0:4] = -alpha * n / c_b, alpha * bore_area / c_b, k_li / c_b, -k_li / c_b  # Eq. 6
    f[4, 1] = 1.0  # x' = v
    e = expm(f * T_S)
    return e[:5, :5], e[:5, 5:]


def _rel_err(got: np.ndarray, want: np.ndarray) -> float:
    """Largest entry error relative to its row's largest entry (rows differ by 1e10)."""
    scale = np.max(np.abs(want), axis=1, keepdims=True)
    return float(np.max(np.abs(got - want) / scale))


def test_the_fits_model_at_a_known_position_is_eq_17_with_the_chambers_there():
    """Four windows at x = 0.05, 0.20, 0.45 m and a slow ramp about 0.55 m (its mean taken):
    identification's discrete model in each equals the ZOH of Eq. 13-15 built here with the
    chamber capacitances of Eq. 7-8 at that position, on each low side."""
    hp = HydraulicParams()
    w = ident._window_samples(_log_at([np.zeros(1)], 0, 0), ident.IdentificationSettings())
    ramp = np.linspace(0.53, 0.57, w)
    windows = [np.full(w, 0.05), np.full(w, 0.20), np.full(w, 0.45), ramp]
    log = _log_at(windows, 80e5, 20e5)
    prob = ident._Problem(log, hp, ident.IdentificationSettings(), [0, w, 2 * w, 3 * w])
    a_b, b_b, a_a, b_a = prob.matrices(VALUES)
    worst = 0.0
    for i, x in enumerate((0.05, 0.20, 0.45, float(np.mean(ramp)))):
        for side, a, b in (("b", a_b, b_b), ("a", a_a, b_a)):
            a_want, b_want = _zoh_by_hand(hp, x, side)
            worst = max(worst, _rel_err(a[i], a_want), _rel_err(b[i], b_want))
    assert worst < 1e-9, f"model against Eq. 17 at x: measured {worst:.3g}, limit 1e-9"
    # and the windows differ: the position is used (0.05 m against 0.45 m moves C_HA by 2x)
    assert _rel_err(a_b[0], a_b[2]) > 1e-3


def test_the_fits_model_at_mid_stroke_is_the_observers_model():
    """At mid-stroke identification's model is the one the observer designs on
    (LinearModel.from_params, discretised), for the same parameters, on each low side. (K at
    the specification's: the fit holds the charge line's small oil share at that K.)"""
    hp = HydraulicParams()
    values = {**VALUES, "bulk_modulus_pa": hp.bulk_modulus_pa}
    settings = ident.IdentificationSettings()
    w = ident._window_samples(_log_at([np.zeros(1)], 0, 0), settings)
    log = _log_at([np.full(w, hp.cylinder.stroke_m / 2.0)] * 3, 80e5, 20e5)
    prob = ident._Problem(log, hp, settings, [0, w, 2 * w])
    a_b, b_b, a_a, b_a = prob.matrices(values)
    for side, a, b in (("b", a_b, b_b), ("a", a_a, b_a)):
        lm = ident.linear_model(hp, values, side)
        assert isinstance(lm, LinearModel)
        d = lm.discretise(T_S)
        # the observer's state has no x: compare the (V, v, p_A, p_B) block
        err = max(_rel_err(a[0][:4, :4], d.A), _rel_err(b[0][:4], d.B))
        assert err < 1e-9, (
            f"mid-stroke model against the observer's: measured {err:.3g}, limit 1e-9"
        )


# -- the standard errors ----------------------------------------------------------------------
class _LinearProblem:
    """A fit of identification's form (five parameters, one nuisance offset per window,
    residuals in window blocks of W x 4 rows, weighted by the noise) on a linear model
    y = X beta + noise, so that the standard errors have a closed form."""

    W = 3
    rows_per = 4 * W

    def __init__(self, nw: int, sigma: float, rng: np.random.Generator) -> None:
        self.nw = nw
        n = nw * self.rows_per
        self.sigma = sigma
        shared = rng.normal(size=(n, 5))
        offsets = np.kron(np.eye(nw), np.ones((self.rows_per, 1)))
        self.X = np.hstack([shared, offsets])
        self.beta = np.concatenate([[0.3, -1.2, 0.7, 2.0, -0.4], rng.normal(size=nw)])
        self.y = self.X @ self.beta

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        return self.y + self.sigma * rng.normal(size=self.y.size)

    def residuals(self, z: np.ndarray) -> np.ndarray:
        return (self.X @ z - self.y_obs) / self.sigma

    def sparsity(self) -> None:
        return None

    def unpack(self, z: np.ndarray):
        return dict(zip(ident.PARAMETER_NAMES, z[:5].tolist())), z[5:]


def _fit(prob: _LinearProblem, y_obs: np.ndarray):
    prob.y_obs = y_obs
    _res, _values, _nuis, se, se_iid = ident._fit(prob, np.zeros(prob.X.shape[1]))
    return _res.x, se, se_iid


def test_standard_errors_are_the_textbook_formulas():
    """On a linear fit: the plain standard errors are sqrt(diag(s^2 (X^T X)^-1)), s^2 = RSS /
    (n - p); the cluster-robust ones the sandwich (X^T X)^-1 (sum_w X_w^T e_w e_w^T X_w)
    (X^T X)^-1 G / (G - 1), both computed here from the least-squares solution."""
    rng = np.random.default_rng(3)
    prob = _LinearProblem(nw=8, sigma=0.5, rng=rng)
    y = prob.draw(rng)
    z, se, se_iid = _fit(prob, y)
    X = prob.X
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    np.testing.assert_allclose(z, beta, rtol=0, atol=1e-7)
    e = y - X @ beta
    n, p = X.shape
    xtx_inv = np.linalg.inv(X.T @ X)
    want_iid = np.sqrt(np.diag(e @ e / (n - p) * xtx_inv))[:5]
    meat = sum(
        np.outer(X[s].T @ e[s], X[s].T @ e[s])
        for s in (slice(w * prob.rows_per, (w + 1) * prob.rows_per) for w in range(prob.nw))
    )
    g = prob.nw
    want_cr = np.sqrt(np.diag(xtx_inv @ meat @ xtx_inv * g / (g - 1)))[:5]
    err_iid = float(np.max(np.abs(se_iid / want_iid - 1.0)))
    err_cr = float(np.max(np.abs(se / want_cr - 1.0)))
    assert err_iid < 1e-6, f"s^2 (X^T X)^-1: measured {err_iid:.3g}, limit 1e-6"
    assert err_cr < 1e-6, f"sandwich: measured {err_cr:.3g}, limit 1e-6"


def test_standard_errors_are_the_spread_of_fits_with_known_noise():
    """200 fits of the same design with fresh noise of known sigma: the spread of the fitted
    parameters, and the standard errors on average (the cluster-robust one, noisier with 20
    clusters, to within 15 %), are the exact sigma sqrt(diag((X^T X)^-1)) of the design."""
    rng = np.random.default_rng(11)
    prob = _LinearProblem(nw=20, sigma=0.2, rng=rng)
    fits, ses, ses_iid = [], [], []
    for _ in range(200):
        z, se, se_iid = _fit(prob, prob.draw(rng))
        fits.append(z[:5])
        ses.append(se)
        ses_iid.append(se_iid)
    spread = np.std(np.array(fits), axis=0, ddof=1)
    exact = prob.sigma * np.sqrt(np.diag(np.linalg.inv(prob.X.T @ prob.X)))[:5]
    # 200 draws: the sample standard deviation is good to about 1/sqrt(2 x 199) = 5 %
    e_spread = float(np.max(np.abs(spread / exact - 1.0)))
    e_iid = float(np.max(np.abs(np.mean(ses_iid, axis=0) / exact - 1.0)))
    e_cr = float(np.max(np.abs(np.mean(ses, axis=0) / exact - 1.0)))
    assert e_spread < 0.15, f"spread of the fits: measured {e_spread:.3g}, limit 0.15"
    assert e_iid < 0.02, f"mean plain standard error: measured {e_iid:.3g}, limit 0.02"
    assert e_cr < 0.15, f"mean cluster-robust standard error: measured {e_cr:.3g}, limit 0.15"
