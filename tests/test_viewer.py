"""Rerun viewing (issue 7): the .rrd holds the recording's data, and the real viewer draws it.

The .rrd is read back with ``rr.chunk.RrdReader`` (rerun-sdk 0.41 has no ``rerun.dataframe``
module any more; its DataFusion reader needs the optional ``datafusion`` package). The viewer
screenshot test needs Xvfb and a Vulkan driver (Debian: ``apt-get install xvfb
mesa-vulkan-drivers``); it skips without them, except in CI (``CI`` set), where it fails.
"""

from __future__ import annotations

import os
import shutil
from collections import defaultdict
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun_screenshot import rerun_executable, screenshot, virtual_display, vulkan_icd_files

from skidsteer.records.recording import read_recording
from skidsteer.records.run_file import save_run
from skidsteer.run.simulation import simulate
from skidsteer.views.viewer import (
    ALARMS,
    NoDisplayError,
    alarm_edges,
    geom_visuals,
    load_mjcf,
    quadrant_switches,
    recording_to_rerun,
)

PAYLOADS_KG = [0.0, 600.0]
BAR = 1e-5


@pytest.fixture(scope="module")
def converted(tmp_path_factory: pytest.TempPathFactory) -> dict[float, tuple[Path, Path]]:
    """payload -> (mcap, rrd) of a lower-fast run (3 s of simulation each)."""
    out: dict[float, tuple[Path, Path]] = {}
    tmp = tmp_path_factory.mktemp("viewer")
    for payload in PAYLOADS_KG:
        mcap = save_run(simulate("lower-fast", payload_kg=payload), tmp / f"lf{payload:g}.mcap")
        rrd = recording_to_rerun(mcap, rrd_path=tmp / f"lf{payload:g}.rrd")
        assert rrd is not None
        out[payload] = (mcap, rrd)
    return out


class Entities:
    """Temporal rows per entity (all chunks merged, sorted by sim_time) and static rows."""

    def __init__(self, rrd: Path) -> None:
        temporal: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        self.static: dict[str, dict[str, list]] = defaultdict(dict)
        for chunk in rr.chunk.RrdReader(rrd).stream().to_chunks():
            batch = chunk.to_record_batch()
            if chunk.is_static:
                for name in batch.schema.names:
                    if not name.startswith("rerun.controls"):
                        self.static[chunk.entity_path][name] = batch.column(name).to_pylist()
            else:
                temporal[chunk.entity_path].append(batch)
        self.temporal: dict[str, dict[str, Any]] = {}
        for path, batches in temporal.items():
            cols: dict[str, list[pa.Array]] = defaultdict(list)
            for b in batches:
                for name in b.schema.names:
                    cols[name].append(b.column(name))
            merged = {n: pa.concat_arrays(a) for n, a in cols.items()}
            t = merged["sim_time"].cast(pa.int64()).to_numpy()
            order = np.argsort(t, kind="stable")
            table: dict[str, Any] = {"sim_time_ns": t[order]}
            for name, arr in merged.items():
                if name in ("sim_time", "rerun.controls.RowId"):
                    continue
                if pa.types.is_list(arr.type):
                    values = arr.to_pylist()  # one list (the row's batch) per row
                    table[name] = [values[i] for i in order]
                else:
                    table[name] = arr.to_numpy()[order]
            self.temporal[path] = table

    def scalars(self, path: str) -> np.ndarray:
        """(rows, series) array of the Scalars of ``path``."""
        return np.array([list(v) for v in self.temporal[path]["Scalars:scalars"]], dtype=float)


@pytest.fixture(scope="module")
def entities(converted: dict[float, tuple[Path, Path]]) -> dict[float, Entities]:
    return {p: Entities(rrd) for p, (_, rrd) in converted.items()}


def _ns(t_s: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(t_s) * 1e9).astype(np.int64)


@pytest.mark.parametrize("payload", PAYLOADS_KG)
def test_rrd_holds_the_entities(converted, entities, payload):
    ents = entities[payload]
    for path in (
        "/plots/pressure",
        "/plots/dp/truth",
        "/plots/dp/observer",
        "/plots/dp/predicted_at_target",
        "/plots/displacement",
        "/plots/velocity",
        "/plots/phi",
        "/plots/quadrant",
        "/plots/load_force/truth",
        "/plots/load_force/estimate",
        "/world/boom",
        "/world/bucket",
        "/world/payload",
        "/world/frame",  # on its tyres: it heaves and pitches
        "/world/lift_cylinders/barrel",
        "/plots/wheel_loads",
        "/plots/frame/heave",
        "/plots/frame/pitch",
        "/events/quadrant",
    ):
        assert path in ents.temporal, f"{path} missing; have {sorted(ents.temporal)}"
    for path in ("/world/frame/chassis", "/world/boom/arm_left", "/run/info"):
        assert path in ents.static, f"{path} missing; have {sorted(ents.static)}"
    # The empty bucket draws no soil; a loaded one does.
    assert ("/world/payload/payload_heap" in ents.static) == (payload > 0)
    reader = rr.chunk.RrdReader(converted[payload][1])
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1  # the default blueprint travels with the data


@pytest.mark.parametrize("payload", PAYLOADS_KG)
def test_rrd_values_equal_the_recording(converted, entities, payload):
    rec = read_recording(converted[payload][0])
    ents = entities[payload]
    boom, obs = rec.boom, rec.observer
    assert obs is not None and rec.tf is not None
    dt = load_mjcf(rec.attachments["skidsteer.xml"]).opt.timestep

    pressure = ents.temporal["/plots/pressure"]
    assert len(pressure["sim_time_ns"]) == len(boom["t_s"])
    np.testing.assert_array_equal(pressure["sim_time_ns"], _ns(boom["t_s"]))
    np.testing.assert_array_equal(pressure["step"], np.rint(boom["t_s"] / dt).astype(int))
    values = ents.scalars("/plots/pressure")
    np.testing.assert_allclose(values[:, 0], boom["p_a_pa"] * BAR, rtol=1e-12, atol=0)
    np.testing.assert_allclose(values[:, 1], boom["p_b_pa"] * BAR, rtol=1e-12, atol=0)
    np.testing.assert_allclose(
        ents.scalars("/plots/dp/truth")[:, 0], boom["dp_pa"] * BAR, rtol=1e-12, atol=1e-12
    )
    np.testing.assert_array_equal(ents.scalars("/plots/quadrant")[:, 0], boom["quadrant"])
    np.testing.assert_array_equal(ents.scalars("/plots/velocity")[:, 0], boom["v_mps"])

    observer = ents.temporal["/plots/dp/observer"]
    assert len(observer["sim_time_ns"]) == len(obs["t_s"])
    np.testing.assert_array_equal(observer["sim_time_ns"], _ns(obs["t_s"]))
    np.testing.assert_array_equal(observer["step"], np.rint(obs["t_s"] / dt).astype(int))
    np.testing.assert_allclose(
        ents.scalars("/plots/dp/observer")[:, 1], obs["dp_pred_pa"] * BAR, rtol=1e-12, atol=1e-12
    )
    # The same prediction, placed at the time it predicts.
    shifted = ents.temporal["/plots/dp/predicted_at_target"]
    np.testing.assert_array_equal(shifted["sim_time_ns"], _ns(obs["t_s"] + obs["horizon_s"]))
    np.testing.assert_allclose(
        ents.scalars("/plots/load_force/estimate")[:, 0],
        obs["load_force_hat_n"] * 1e-3,
        rtol=1e-12,
    )

    # Body poses: /tf at 50 Hz, MuJoCo wxyz -> Rerun xyzw (float32 in Rerun).
    t_tf, names, pos, quat = rec.tf
    j = names.index("boom")
    boom_tf = ents.temporal["/world/boom"]
    assert len(boom_tf["sim_time_ns"]) == len(t_tf)
    translation = np.array([v[0] for v in boom_tf["Transform3D:translation"]])
    quaternion = np.array([v[0] for v in boom_tf["Transform3D:quaternion"]])
    np.testing.assert_allclose(translation, pos[:, j], atol=1e-6)
    np.testing.assert_allclose(quaternion, quat[:, j][:, [1, 2, 3, 0]], atol=1e-6)

    # Events: one row per alarm rising edge (every recorded alarm flag), one per switch.
    n_alarms = sum(len(alarm_edges(obs[f])) for f in ALARMS)
    assert "alarm" in ALARMS
    logged = ents.temporal.get("/events/alarm", {}).get("sim_time_ns", [])
    assert len(logged) == n_alarms  # none logged where none rose
    switches = quadrant_switches(boom["quadrant"])
    events = ents.temporal["/events/quadrant"]
    np.testing.assert_array_equal(events["sim_time_ns"], _ns(boom["t_s"][switches]))
    k = switches[0]
    assert events["TextLog:text"][0] == [
        f"quadrant {['I', 'II', 'III', 'IV'][boom['quadrant'][k - 1] - 1]} -> "
        f"{['I', 'II', 'III', 'IV'][boom['quadrant'][k] - 1]}"
    ]


def test_capsules_start_half_a_length_back(converted):
    """Rerun's capsule runs from its origin along +z; MuJoCo's is centred: check the ends."""
    rec = read_recording(converted[0.0][0])
    model = load_mjcf(rec.attachments["skidsteer.xml"])
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    capsules = [v for v in geom_visuals(model) if v.kind == "capsule"]
    assert {v.name for v in capsules} == {"arm_left", "arm_right"}
    for v in capsules:
        g = model.geom(v.name).id
        b = model.geom_bodyid[g]
        body_r = data.xmat[b].reshape(3, 3)
        q = v.quat_xyzw[[3, 0, 1, 2]]
        geom_r = np.zeros(9)
        mujoco.mju_quat2Mat(geom_r, q)
        axis = body_r @ geom_r.reshape(3, 3)[:, 2]
        start = data.xpos[b] + body_r @ v.pos
        end = start + axis * v.size[1]
        half = model.geom_size[g, 1]
        z = data.geom_xmat[g].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(start, data.geom_xpos[g] - half * z, atol=1e-12)
        np.testing.assert_allclose(end, data.geom_xpos[g] + half * z, atol=1e-12)
        assert v.size[0] == pytest.approx(model.geom_size[g, 0])


def test_mjcf_compiles_while_act_callbacks_are_installed(converted):
    """``run --view`` converts in the process that simulated: callbacks may be installed."""
    xml = read_recording(converted[0.0][0]).attachments["skidsteer.xml"]
    prev_dyn, prev_bias = mujoco.get_mjcb_act_dyn(), mujoco.get_mjcb_act_bias()
    mujoco.set_mjcb_act_dyn(lambda m, d, i: 0.0)
    try:
        model = load_mjcf(xml)
    finally:
        mujoco.set_mjcb_act_dyn(prev_dyn)
        mujoco.set_mjcb_act_bias(prev_bias)
    assert model.nbody == 5 and len(geom_visuals(model)) >= 10


def test_bad_requests_leave_nothing_behind(converted, tmp_path, monkeypatch):
    mcap = converted[0.0][0]
    with pytest.raises(ValueError, match="nothing to do"):
        recording_to_rerun(mcap)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    out = tmp_path / "x.rrd"
    with pytest.raises(NoDisplayError, match="--save"):
        recording_to_rerun(mcap, rrd_path=out, spawn=True)
    with pytest.raises(FileNotFoundError):
        recording_to_rerun(tmp_path / "missing.mcap", rrd_path=out)
    assert list(tmp_path.iterdir()) == []  # no .rrd, no .partial


# --------------------------------------------------------------------------------------------
# The real viewer


def _missing_for_screenshot() -> str | None:
    if shutil.which("Xvfb") is None:
        return "Xvfb not installed (apt-get install xvfb)"
    if not vulkan_icd_files():
        return "no Vulkan driver (apt-get install mesa-vulkan-drivers)"
    if rerun_executable() is None:
        return "rerun CLI not found"
    return None


def _busy(region: np.ndarray) -> float:
    """Fraction of pixels that differ from the region's most common colour (background)."""
    flat = region.reshape(-1, region.shape[-1])
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    background = colours[np.argmax(counts)]
    return float(np.mean(np.any(flat != background, axis=1)))


def test_viewer_screenshot_is_not_blank(converted, tmp_path):
    missing = _missing_for_screenshot()
    if missing is not None:
        if os.environ.get("CI"):
            pytest.fail(f"CI installs the viewer test's packages, but: {missing}")
        pytest.skip(missing)
    image_mod = pytest.importorskip("PIL.Image")
    png = tmp_path / "shot.png"
    with virtual_display() as display:
        screenshot(converted[0.0][1], png, display=display, window_size="1280x720")
    img = np.asarray(image_mod.open(png).convert("RGB")).astype(np.int16)
    h, w, _ = img.shape
    # Layout (blueprint): 3D view top-left (2/5 of the width), plot grid on the right.
    view3d = img[int(0.1 * h) : int(0.7 * h), int(0.02 * w) : int(0.38 * w)]
    plots = img[int(0.08 * h) : int(0.9 * h), int(0.42 * w) : int(0.98 * w)]
    # An empty recording under the same blueprint gives std 7.5 and no orange pixels in the
    # 3D view, and 0.07 % saturated pixels in the plots (panel frames, grid and text only);
    # this run gives std 30, 5.6 % orange and 2 % coloured traces.
    assert view3d.std() > 15.0, f"3D view looks blank (std {view3d.std():.1f})"
    assert _busy(plots) > 0.03, "plot panels are almost uniform"
    r, g, b = view3d[..., 0], view3d[..., 1], view3d[..., 2]
    orange = (r > 150) & (g > 50) & (g < 170) & (b < 80) & (r - b > 100)
    assert orange.mean() > 0.005, f"no painted machine in the 3D view ({orange.mean():.2%})"
    coloured = (plots.max(axis=-1) - plots.min(axis=-1)) > 80
    assert coloured.mean() > 0.005, f"no coloured traces in the plots ({coloured.mean():.2%})"
