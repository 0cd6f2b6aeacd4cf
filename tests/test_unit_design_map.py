"""The design map's boundary read off a hand-built map (no simulation): oscillating payloads
that are not a prefix of the grid, a grid given out of order, and the expected boundary
worked out here by hand from the table."""

from __future__ import annotations

import math

from skidsteer.run.scenarios import resolve
from skidsteer.studies import design_map as dm

# Given out of order on purpose: the boundary reads the payloads sorted.
PAYLOADS_KG = (200.0, 0.0, 300.0, 50.0, 100.0, 400.0)
SPEEDS = (0.5, 1.0)
# (controller, speed) -> the payloads that oscillate: gaps, a lone heavy one, none, all.
OSCILLATING = {
    ("baseline", 0.5): {0.0, 100.0},  # 50 kg quiet between: not a prefix
    ("baseline", 1.0): {50.0, 200.0, 300.0},  # the empty bucket quiet, 100 kg quiet
    ("predictive", 0.5): set(),
    ("predictive", 1.0): set(PAYLOADS_KG),
}


def _hand_built_map() -> dm.MapResult:
    spec = dm.MapSpec(resolve("lower-fast"), PAYLOADS_KG, SPEEDS)
    rows = [
        {
            "controller": c,
            "panel": panel.label,
            "vary_name": panel.vary_name,
            "vary_value": panel.vary_value,
            "speed": s,
            "payload_kg": p,
            "oscillating": p in OSCILLATING[c, s],
        }
        for c, panel, s, p in spec.cells()
    ]
    return dm.MapResult(spec, rows, skipped=0, ran=len(rows))


def test_the_boundary_of_a_hand_built_map():
    """Sorted grid 0, 50, 100, 200, 300, 400 kg. Heaviest oscillating 100 kg -> boundary
    half-way to 200 kg (150); heaviest 300 kg -> half-way to 400 (350); none -> the grid's
    first payload (0); the heaviest of the grid oscillates -> beyond the grid (NaN)."""
    got = {(b["controller"], b["speed"]): b for b in dm.boundary(_hand_built_map())}
    want = {  # (oscillating cells, heaviest oscillating, boundary), by hand
        ("baseline", 0.5): (2, 100.0, 150.0),
        ("baseline", 1.0): (3, 300.0, 350.0),
        ("predictive", 0.5): (0, math.nan, 0.0),
        ("predictive", 1.0): (6, 400.0, math.nan),
    }
    assert set(got) == set(want)
    for key, (cells, last, edge) in want.items():
        b = got[key]
        found = (b["oscillating_cells"], b["last_oscillating_kg"], b["boundary_kg"])
        same = found[0] == cells and all(
            (math.isnan(x) and math.isnan(y)) or x == y
            for x, y in ((found[1], last), (found[2], edge))
        )
        assert same, f"{key}: measured {found}, expected {(cells, last, edge)}"


def test_the_region_count_of_a_hand_built_map():
    result = _hand_built_map()
    assert dm.region_cells(result, "baseline") == 5
    assert dm.region_cells(result, "predictive") == len(PAYLOADS_KG)
