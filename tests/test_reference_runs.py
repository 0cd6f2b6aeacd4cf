"""Regression against small reference recordings (Hopsan-style validation models).

tests/reference/runs.json holds three runs decimated to 100 Hz (dp, v, x) and the observer's
prediction at 100 Hz, made with the circuit of oil balances and force-balanced check valves.
A change of physics, numerics or observer shows up here channel by channel; the tolerances
are stated per channel. Regenerate deliberately (and say why in the commit) when the physics
is meant to change.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from skidsteer.run.simulation import simulate

REFERENCE = json.loads((Path(__file__).parent / "reference" / "runs.json").read_text())
TOLERANCE = {"dp_bar": 0.5, "v_mps": 2e-3, "x_m": 1e-3, "dp_pred_bar": 1.0}


@pytest.mark.parametrize("key", sorted(REFERENCE))
def test_run_matches_reference(key):
    ref = REFERENCE[key]
    scenario, payload = key.rsplit("_", 1)
    run = simulate(scenario, payload_kg=float(payload.removesuffix("kg")))
    b, o = run.boom, run.observer
    got = {
        "dp_bar": b["dp_pa"][::10] / 1e5,
        "v_mps": b["v_mps"][::10],
        "x_m": b["x_m"][::10],
        "dp_pred_bar": o["dp_pred_pa"][::2] / 1e5,
    }
    np.testing.assert_allclose(b["t_s"][::10], ref["t_s"], atol=1e-9)
    for name, tol in TOLERANCE.items():
        err = np.max(np.abs(got[name] - np.asarray(ref[name])))
        assert err <= tol, f"{key} {name}: max difference {err:.4g} > {tol}"
    assert run.quadrant_switches() == ref["quadrant_switches"]
