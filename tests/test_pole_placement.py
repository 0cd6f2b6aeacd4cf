"""The observer's gain, kept on disk per design, and the zero-order hold without scipy.signal:
both must give scipy.signal's own results bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from hydraulics.circuit import HydraulicParams
from observer import pole_placement
from observer.linear_model import LinearModel
from observer.predictive import ObserverParams, design, observer_pole_targets


def _problem(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(4, 4)) * 0.3 + np.eye(4) * 0.5
    c = rng.normal(size=(3, 4))
    return a, c, np.array([0.3, 0.4, 0.5, 0.6])


def test_the_kept_gain_is_scipy_s_bit_for_bit_and_is_read_back(tmp_path, monkeypatch):
    from scipy.signal import place_poles

    monkeypatch.setattr(pole_placement, "CACHE_DIR", tmp_path / "gains")
    a, c, poles = _problem(1)
    want = place_poles(a.T, c.T, poles).gain_matrix.T
    first = pole_placement.observer_gain(a, c, poles)
    np.testing.assert_array_equal(first, want)
    assert len(list((tmp_path / "gains").glob("*.npy"))) == 1
    assert not list((tmp_path / "gains").glob("*.partial"))
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(a - first @ c).real), poles, atol=1e-9)

    # read back, not computed: place_poles is not called again
    import scipy.signal

    def refuse(*args, **kwargs):  # pragma: no cover - failing is the point
        raise AssertionError("place_poles called for a kept gain")

    monkeypatch.setattr(scipy.signal, "place_poles", refuse)
    np.testing.assert_array_equal(pole_placement.observer_gain(a, c, poles), want)
    # another problem is another file (and here computed, so refused)
    a2, c2, _ = _problem(2)
    with pytest.raises(AssertionError, match="place_poles called"):
        pole_placement.observer_gain(a2, c2, poles)


def test_a_gain_that_cannot_be_kept_is_computed_each_time(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setattr(pole_placement, "CACHE_DIR", blocker / "gains")
    a, c, poles = _problem(3)
    from scipy.signal import place_poles

    np.testing.assert_array_equal(
        pole_placement.observer_gain(a, c, poles), place_poles(a.T, c.T, poles).gain_matrix.T
    )


def test_poles_it_cannot_place_raise_and_nothing_is_kept(tmp_path, monkeypatch):
    monkeypatch.setattr(pole_placement, "CACHE_DIR", tmp_path / "gains")
    a, c, _ = _problem(4)
    with pytest.raises(ValueError):
        pole_placement.observer_gain(a, c, np.array([0.5, 0.5, 0.5, 0.5, 0.5]))
    assert not list(tmp_path.glob("gains/*.npy"))


def test_the_observer_design_is_the_one_scipy_places(tmp_path, monkeypatch):
    """The whole design through the kept gain: L as place_poles gives it in the scaled
    coordinates the design uses."""
    from scipy.signal import place_poles

    monkeypatch.setattr(pole_placement, "CACHE_DIR", tmp_path / "gains")
    hp, op = HydraulicParams(), ObserverParams()
    got = design(hp, op, 600.0)
    s_x = np.diag([hp.pump.displacement_max_m3, 0.2, 1e7, 1e7])
    s_y = np.diag([hp.pump.displacement_max_m3, 1e7, 1e7])
    a_s = np.linalg.solve(s_x, got.A @ s_x)
    c_s = np.linalg.solve(s_y, got.C @ s_x)
    l_s = place_poles(a_s.T, c_s.T, observer_pole_targets(op)).gain_matrix.T
    np.testing.assert_array_equal(got.L, s_x @ l_s @ np.linalg.inv(s_y))


def test_the_zero_order_hold_is_scipy_s_bit_for_bit():
    """Eq. 17's discretisation as scipy.signal.cont2discrete(method='zoh') gives it."""
    from scipy.signal import cont2discrete

    lm = LinearModel.from_params(HydraulicParams(), 600.0, 0.0)
    for ts in (0.005, 0.001, 0.02):
        dm = lm.discretise(ts)
        b_aug = np.hstack([lm.G, lm.G_load])
        a_d, b_d, c_d, _, _ = cont2discrete(
            (lm.F, b_aug, lm.C, np.zeros((lm.C.shape[0], 2))), ts, method="zoh"
        )
        np.testing.assert_array_equal(dm.A, a_d)
        np.testing.assert_array_equal(dm.B, b_d)
        np.testing.assert_array_equal(dm.C, c_d)
