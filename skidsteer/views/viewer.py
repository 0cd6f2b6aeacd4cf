"""Rerun viewing of a recording (DESIGN.md section 8).

:func:`recording_to_rerun` turns an MCAP recording (``skidsteer.records.recording``) into a Rerun
recording, saved to an ``.rrd`` (headless) and/or streamed to a spawned viewer:

- ``world/<body>/<geom>``: static geometry from the MJCF attachment (the model as run, with
  the payload), one entity per visible geom (groups 0-2, as MuJoCo's viewer shows them): box ->
  ``Boxes3D``, capsule -> ``Capsules3D`` (Rerun's capsule starts at its origin, so it is
  shifted by minus its half length along its axis), cylinder -> ``Cylinders3D``, sphere and
  ellipsoid -> ``Ellipsoids3D``, mesh -> ``Mesh3D``, plane -> a thin box. Colours follow MuJoCo's
  rule: the material's rgba, unless the geom sets its own. The payload heap is not drawn when
  the payload body holds the 1 g "empty" stand-in (``skidsteer.machine.multibody``).
- ``world/<body>``: ``Transform3D`` with the body's world pose; every body is a direct child
  of ``world``. Bodies in ``/tf`` get one row per tf sample (MuJoCo wxyz -> Rerun xyzw), the
  others one static pose from the model's keyframe through ``mj_kinematics``.
- ``world/lift_cylinders/{barrel,rod}``: each spatial tendon drawn between its sites as a
  barrel (from the base site, 90 % of the retracted length) and a thinner rod, per tf sample.
- ``plots/...``: every BoomState and ObserverState signal as ``Scalars`` sent column-wise
  (``rr.send_columns``), several series per entity, in display units (bar, kN, cm^3/rev, deg;
  the series name says which). ``plots/dp/observer`` holds the prediction at the time it was
  issued (t, so its lead over the truth is visible); ``plots/dp/predicted_at_target`` holds the
  same values at the time they predict (t + horizon_s, on top of the truth when the prediction
  is right).
- ``events/alarm``, ``events/quadrant``: ``TextLog`` rows at alarm rising edges (predictive
  observer and both baselines) and quadrant switches; ``plots/dp/alarm`` marks the predictive
  alarms on the dp plot.
- ``run/info``: a markdown document with the scenario metadata; also sent as recording
  properties.

Timelines: ``sim_time`` (duration, simulation time) and ``step`` (sequence, simulation step
index ``round(t_s / timestep)``, so 1 kHz boom rows, 200 Hz observer rows and 50 Hz tf rows
share one step axis). A default blueprint (3D view beside the time-series panels) is sent with
the data.

Reading back: ``rerun.dataframe`` is gone in rerun-sdk 0.41; ``rr.chunk.RrdReader(path)``
streams the chunks (``Chunk.to_record_batch()`` gives Arrow), and ``.store().reader(...)``
gives a DataFusion frame when the ``datafusion`` package is installed.

``skidsteer run ... --view``: the run finishes and writes its MCAP, then the same conversion
streams to a spawned viewer (``recording_to_rerun(path, spawn=True)``); nothing is streamed
while the simulation runs (a 10 s run converts in well under a second, see
``benchmarks/bench_view.py``).
"""

from __future__ import annotations

import json
import os
import re
import sys
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from skidsteer import signals
from skidsteer.records.atomic import atomic_target
from skidsteer.records.recording import Recording, read_recording

__all__ = [
    "SIM_TIME",
    "STEP",
    "GeomVisual",
    "NoDisplayError",
    "build_blueprint",
    "display_available",
    "geom_visuals",
    "load_mjcf",
    "log_recording",
    "recording_to_rerun",
    "view_recording",
]

SIM_TIME = "sim_time"
STEP = "step"
MJCF_ATTACHMENT = "skidsteer.xml"
#: MuJoCo's viewer shows geom groups 0, 1 and 2 by default; the model's collision class is 3.
VISIBLE_GROUPS = frozenset({0, 1, 2})
#: The machine stands in a 1 g payload for "empty" (MuJoCo rejects a massless leaf body).
EMPTY_PAYLOAD_KG = 1e-3
#: MuJoCo's default geom rgba: a geom with a material and this rgba takes the material's colour.
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
#: Barrel length as a fraction of the retracted pin-to-pin length; the rod shows the rest.
_BARREL_FRACTION = 0.9
_EYE_POSITION = (3.3, -4.6, 2.6)
_EYE_TARGET = (0.5, 0.0, 1.2)

Source = signals.Channel


class NoDisplayError(RuntimeError):
    """``spawn=True`` where no viewer window can open (no display)."""


# --------------------------------------------------------------------------------------------
# Geometry from the MJCF


@dataclass(frozen=True)
class GeomVisual:
    """One drawable geom in its body's frame (pose of the Rerun primitive, not of the geom)."""

    body: str
    name: str
    kind: Literal["box", "capsule", "cylinder", "ellipsoid", "mesh"]
    pos: np.ndarray  # (3,) primitive origin in the body frame
    quat_xyzw: np.ndarray  # (4,) primitive orientation in the body frame
    size: np.ndarray  # box/ellipsoid: half sizes (3,); capsule/cylinder: (radius, length)
    rgba: np.ndarray  # (4,) uint8
    vertices: np.ndarray | None = None  # mesh only, (V, 3) in the geom frame
    faces: np.ndarray | None = None  # mesh only, (F, 3)
    normals: np.ndarray | None = None  # mesh only, (V, 3)


def load_mjcf(xml: str | bytes) -> mujoco.MjModel:
    """Compile the MJCF attachment for drawing only.

    The user-dynamics/-bias actuators of the hydraulic lift are turned into plain ones first:
    the geometry does not depend on them, and MuJoCo refuses to compile a user-dynamics model
    while act callbacks are installed (process-global state, e.g. right after ``skidsteer
    run`` in the same process), so this compiles whatever the callback state.
    """
    text = xml.decode("utf-8") if isinstance(xml, bytes | bytearray) else xml
    spec = mujoco.MjSpec.from_string(text)
    for act in spec.actuators:
        if act.dyntype == mujoco.mjtDyn.mjDYN_USER:
            act.dyntype = mujoco.mjtDyn.mjDYN_NONE
            act.actdim = -1
        if act.biastype == mujoco.mjtBias.mjBIAS_USER:
            act.biastype = mujoco.mjtBias.mjBIAS_NONE
    return spec.compile()


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, prefix: str) -> str:
    name = mujoco.mj_id2name(model, obj, i) or f"{prefix}{i}"
    return re.sub(r"[^A-Za-z0-9_\-]", "_", name)  # one entity-path part, no escaping needed


def body_names(model: mujoco.MjModel) -> list[str]:
    """Entity-path names of the bodies (body 0 is ``worldbody``)."""
    return ["worldbody"] + [
        _name(model, mujoco.mjtObj.mjOBJ_BODY, i, "body_") for i in range(1, model.nbody)
    ]


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=np.float64)[..., [1, 2, 3, 0]]


def _rotate(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q_wxyz`` (..., 4), broadcasting."""
    w = q_wxyz[..., :1]
    u = q_wxyz[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    # MuJoCo's own rule (mjv_addGeoms): material colour, overridden by a non-default geom rgba.
    rgba = model.geom_rgba[g].astype(np.float64)
    mat = model.geom_matid[g]
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = model.mat_rgba[mat].astype(np.float64)
    return np.round(np.clip(rgba, 0.0, 1.0) * 255.0).astype(np.uint8)


def _mesh(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = model.geom_dataid[g]
    va, vn = model.mesh_vertadr[m], model.mesh_vertnum[m]
    fa, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
    verts = model.mesh_vert[va : va + vn].astype(np.float64)
    faces = model.mesh_face[fa : fa + fn].astype(np.uint32)
    # Area-weighted vertex normals: smooth shading without depending on MuJoCo's normal layout.
    tri = verts[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(verts)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    norm = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, norm, out=np.zeros_like(normals), where=norm > 0)
    return verts, faces, normals


def geom_visuals(model: mujoco.MjModel) -> list[GeomVisual]:
    """The drawable geoms of ``model``, each posed in its body's frame."""
    bodies = body_names(model)
    out: list[GeomVisual] = []
    gt = mujoco.mjtGeom
    for g in range(model.ngeom):
        if int(model.geom_group[g]) not in VISIBLE_GROUPS:
            continue
        b = int(model.geom_bodyid[g])
        if bodies[b] == "payload" and model.body_mass[b] <= EMPTY_PAYLOAD_KG * 1.0001:
            continue  # the empty-bucket stand-in: no soil to draw
        rgba = _geom_rgba(model, g)
        if rgba[3] == 0:
            continue
        kind = int(model.geom_type[g])
        pos = model.geom_pos[g].astype(np.float64)
        quat = model.geom_quat[g].astype(np.float64)
        size = model.geom_size[g].astype(np.float64)
        name = _name(model, mujoco.mjtObj.mjOBJ_GEOM, g, "geom_")
        common = {"body": bodies[b], "name": name, "rgba": rgba, "quat_xyzw": _wxyz_to_xyzw(quat)}
        if kind == gt.mjGEOM_BOX:
            out.append(GeomVisual(kind="box", pos=pos, size=size.copy(), **common))
        elif kind == gt.mjGEOM_PLANE:
            # An infinite plane (size 0) is drawn 10 m x 10 m.
            half = np.where(size[:2] > 0, size[:2], 5.0)
            size3 = np.array([half[0], half[1], 1e-3])
            out.append(GeomVisual(kind="box", pos=pos, size=size3, **common))
        elif kind in (gt.mjGEOM_SPHERE, gt.mjGEOM_ELLIPSOID):
            half = np.full(3, size[0]) if kind == gt.mjGEOM_SPHERE else size.copy()
            out.append(GeomVisual(kind="ellipsoid", pos=pos, size=half, **common))
        elif kind == gt.mjGEOM_CAPSULE:
            r, h = size[0], size[1]
            # MuJoCo's capsule is centred on its origin; Rerun's starts at it and runs along +z.
            start = pos - _rotate(quat, np.array([0.0, 0.0, h]))
            out.append(GeomVisual(kind="capsule", pos=start, size=np.array([r, 2 * h]), **common))
        elif kind == gt.mjGEOM_CYLINDER:
            r, h = size[0], size[1]
            out.append(GeomVisual(kind="cylinder", pos=pos, size=np.array([r, 2 * h]), **common))
        elif kind == gt.mjGEOM_MESH and model.geom_dataid[g] >= 0:
            verts, faces, normals = _mesh(model, g)
            out.append(
                GeomVisual(
                    kind="mesh",
                    pos=pos,
                    size=np.ones(3),
                    vertices=verts,
                    faces=faces,
                    normals=normals,
                    **common,
                )
            )
        # hfield and sdf geoms are not drawn (none in the skid-steer model).
    return out


def _geom_archetype(v: GeomVisual) -> Any:
    if v.kind == "box":
        return rr.Boxes3D(
            half_sizes=[v.size],
            centers=[v.pos],
            quaternions=[v.quat_xyzw],
            colors=[v.rgba],
            fill_mode="solid",
        )
    if v.kind == "ellipsoid":
        return rr.Ellipsoids3D(
            half_sizes=[v.size],
            centers=[v.pos],
            quaternions=[v.quat_xyzw],
            colors=[v.rgba],
            fill_mode="solid",
        )
    if v.kind == "capsule":
        return rr.Capsules3D(
            radii=[v.size[0]],
            lengths=[v.size[1]],
            translations=[v.pos],
            quaternions=[v.quat_xyzw],
            colors=[v.rgba],
            fill_mode="solid",
        )
    if v.kind == "cylinder":
        return rr.Cylinders3D(
            radii=[v.size[0]],
            lengths=[v.size[1]],
            centers=[v.pos],
            quaternions=[v.quat_xyzw],
            colors=[v.rgba],
            fill_mode="solid",
        )
    # Mesh3D has no instance pose of its own: bake the geom pose into the vertices.
    assert v.vertices is not None and v.faces is not None and v.normals is not None
    q_wxyz = v.quat_xyzw[[3, 0, 1, 2]]
    return rr.Mesh3D(
        vertex_positions=_rotate(q_wxyz, v.vertices) + v.pos,
        vertex_normals=_rotate(q_wxyz, v.normals),
        triangle_indices=v.faces,
        albedo_factor=v.rgba,
    )


# --------------------------------------------------------------------------------------------
# Time columns


def _time_columns(t_s: np.ndarray, timestep_s: float) -> list[rr.TimeColumn]:
    # Integer nanoseconds rounded like the MCAP log times (TimeColumn's float path truncates).
    t_ns = np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)
    steps = np.rint(np.asarray(t_s, dtype=np.float64) / timestep_s).astype(np.int64)
    return [
        rr.TimeColumn(SIM_TIME, duration=t_ns.astype("timedelta64[ns]")),
        rr.TimeColumn(STEP, sequence=steps),
    ]


def _timestep_s(model: mujoco.MjModel | None, boom_t: np.ndarray) -> float:
    if model is not None:
        return float(model.opt.timestep)
    dt = np.diff(boom_t)
    dt = dt[dt > 0]
    return float(np.median(dt)) if dt.size else 1e-3


# --------------------------------------------------------------------------------------------
# Plots


@dataclass(frozen=True)
class _Series:
    field: str
    name: str
    scale: float
    color: tuple[int, int, int]


@dataclass(frozen=True)
class _Plot:
    entity: str
    source: Source
    series: tuple[_Series, ...]
    shift_by_horizon: bool = False  # plot observer rows at t + horizon_s
    step: bool = False  # step interpolation (discrete signals)


_BAR = signals.BAR
COLORS: dict[str, tuple[int, int, int]] = {
    "white": (235, 235, 235),
    "blue": (31, 119, 180),
    "orange": (255, 127, 14),
    "green": (44, 160, 44),
    "red": (214, 39, 40),
    "purple": (148, 103, 189),
    "grey": (150, 150, 150),
    "brown": (140, 86, 75),
    "pink": (227, 119, 194),
    "cyan": (23, 190, 207),
}


def plots_from(table: Sequence[signals.Signal] = signals.SIGNALS) -> tuple[_Plot, ...]:
    """The plot entities of the signal table, in its order: each entity's series are the
    signals that name it (labels "name [display unit]"); integer signals step."""
    series: dict[str, list[_Series]] = {}
    meta: dict[str, tuple[str, bool, bool]] = {}
    for sig in table:
        for p in sig.plots:
            label = f"{p.label} [{sig.display_unit}]" if sig.display_unit else p.label
            series.setdefault(p.entity, []).append(
                _Series(sig.name, label, sig.display_scale, COLORS[p.color])
            )
            source, shift, step = meta.get(p.entity, (sig.channel, False, False))
            if source != sig.channel:
                raise ValueError(f"plot {p.entity!r} mixes channels {source!r}, {sig.channel!r}")
            meta[p.entity] = (source, shift or p.at_target, step or sig.kind == "int32")
    return tuple(
        _Plot(entity, meta[entity][0], tuple(ss), meta[entity][1], meta[entity][2])  # type: ignore[arg-type]
        for entity, ss in series.items()
    )


PLOTS: tuple[_Plot, ...] = plots_from()

#: Rising edges of these observer flags become alarm events (field -> (label, prediction)).
ALARMS: dict[str, tuple[str, str]] = {
    alarm: (predictor.replace("_", " "), prediction)
    for predictor, (prediction, alarm) in signals.predictors().items()
}
_QUADRANT_NAMES = {1: "I", 2: "II", 3: "III", 4: "IV"}


def _log_plots(
    stream: rr.RecordingStream, recording: Recording, timestep_s: float
) -> dict[str, int]:
    """Send every plot entity column-wise; return the row count per entity."""
    rows: dict[str, int] = {}
    sources: dict[str, dict[str, np.ndarray] | None] = {
        "boom": recording.boom,
        "observer": recording.observer,
    }
    for plot in PLOTS:
        cols = sources[plot.source]
        if cols is None:
            continue
        series = [s for s in plot.series if s.field in cols]  # older files: fewer fields
        if not series:
            continue
        t = np.asarray(cols["t_s"], dtype=np.float64)
        if plot.shift_by_horizon:
            t = t + np.asarray(cols["horizon_s"], dtype=np.float64)
        values = np.column_stack(
            [np.asarray(cols[s.field], dtype=np.float64) * s.scale for s in series]
        )
        stream.log(
            plot.entity,
            rr.SeriesLines(
                names=[s.name for s in series],
                colors=[s.color for s in series],
                widths=[1.5] * len(series),
                interpolation_mode="StepAfter" if plot.step else None,
            ),
            static=True,
        )
        rr.send_columns(
            plot.entity,
            indexes=_time_columns(t, timestep_s),
            columns=rr.Scalars.columns(scalars=values),
            recording=stream,
        )
        rows[plot.entity] = len(t)
    return rows


def alarm_edges(alarm: np.ndarray) -> np.ndarray:
    """Indices where a boolean flag rises (False -> True; a flag set at row 0 counts)."""
    a = np.asarray(alarm, dtype=bool)
    return np.flatnonzero(a & ~np.concatenate([[False], a[:-1]]))


def quadrant_switches(quadrant: np.ndarray) -> np.ndarray:
    """Indices k >= 1 where ``quadrant[k] != quadrant[k - 1]``."""
    q = np.asarray(quadrant)
    return np.flatnonzero(q[1:] != q[:-1]) + 1


def _log_events(stream: rr.RecordingStream, recording: Recording, timestep_s: float) -> None:
    obs = recording.observer
    if obs is not None:
        t_parts: list[np.ndarray] = []
        texts: list[str] = []
        for field, (label, prediction) in ALARMS.items():
            if field not in obs or prediction not in obs:
                continue
            idx = alarm_edges(obs[field])
            pred = obs[prediction]
            horizon = obs["horizon_s"]
            t_parts.append(obs["t_s"][idx])
            texts += [
                f"alarm ({label}): dp predicted {pred[k] * _BAR:+.1f} bar at "
                f"t + {horizon[k] * 1e3:.0f} ms"
                for k in idx
            ]
        if texts:
            t_all = np.concatenate(t_parts)
            order = np.argsort(t_all, kind="stable")
            rr.send_columns(
                "events/alarm",
                indexes=_time_columns(t_all[order], timestep_s),
                columns=rr.TextLog.columns(
                    text=[texts[i] for i in order], level=["WARN"] * len(texts)
                ),
                recording=stream,
            )
        if "alarm" in obs:
            idx = alarm_edges(obs["alarm"])
            if idx.size:
                # Marks on the dp plot at 0 bar: where the alarm says dp will cross.
                stream.log(
                    "plots/dp/alarm",
                    rr.SeriesPoints(
                        names="alarm (predicted crossing)",
                        colors=[COLORS["red"]],
                        markers="Cross",
                        marker_sizes=6.0,
                    ),
                    static=True,
                )
                rr.send_columns(
                    "plots/dp/alarm",
                    indexes=_time_columns(obs["t_s"][idx], timestep_s),
                    columns=rr.Scalars.columns(scalars=np.zeros(idx.size)),
                    recording=stream,
                )
    boom = recording.boom
    if "quadrant" in boom:
        q = boom["quadrant"]
        idx = quadrant_switches(q)
        if idx.size:
            names = [
                f"quadrant {_QUADRANT_NAMES.get(int(q[k - 1]), q[k - 1])} -> "
                f"{_QUADRANT_NAMES.get(int(q[k]), q[k])}"
                for k in idx
            ]
            rr.send_columns(
                "events/quadrant",
                indexes=_time_columns(boom["t_s"][idx], timestep_s),
                columns=rr.TextLog.columns(text=names, level=["INFO"] * len(names)),
                recording=stream,
            )


# --------------------------------------------------------------------------------------------
# 3D


def _static_poses(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """World poses of every body at the model's first keyframe (else qpos0)."""
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    return data.xpos.copy(), data.xquat.copy()


def _body_trajectories(
    model: mujoco.MjModel, recording: Recording
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, list[bool]]:
    """(t (T,) or None, pos (T, nbody, 3), quat_wxyz (T, nbody, 4), moving flag per body)."""
    xpos, xquat = _static_poses(model)
    if recording.tf is None or len(recording.tf[0]) == 0:
        return None, xpos[None], xquat[None], [False] * model.nbody
    t, tf_names, tf_pos, tf_quat = recording.tf
    n_t = len(t)
    pos = np.repeat(xpos[None], n_t, axis=0)
    quat = np.repeat(xquat[None], n_t, axis=0)
    moving = [False] * model.nbody
    for j, name in enumerate(tf_names):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if b > 0:  # tf bodies missing from the model are ignored
            pos[:, b] = tf_pos[:, j]
            quat[:, b] = tf_quat[:, j]
            moving[b] = True
    return np.asarray(t, dtype=np.float64), pos, quat, moving


def _log_bodies(
    stream: rr.RecordingStream,
    model: mujoco.MjModel,
    t: np.ndarray | None,
    pos: np.ndarray,
    quat: np.ndarray,
    moving: list[bool],
    timestep_s: float,
) -> None:
    names = body_names(model)
    for b, name in enumerate(names):
        if b == 0:
            continue  # the world body is the root: identity
        path = f"world/{name}"
        if moving[b] and t is not None:
            rr.send_columns(
                path,
                indexes=_time_columns(t, timestep_s),
                columns=rr.Transform3D.columns(
                    translation=pos[:, b], quaternion=_wxyz_to_xyzw(quat[:, b])
                ),
                recording=stream,
            )
        else:
            stream.log(
                path,
                rr.Transform3D(
                    translation=pos[0, b], quaternion=rr.Quaternion(xyzw=_wxyz_to_xyzw(quat[0, b]))
                ),
                static=True,
            )
    for v in geom_visuals(model):
        stream.log(f"world/{v.body}/{v.name}", _geom_archetype(v), static=True)


def _log_lift_cylinders(
    stream: rr.RecordingStream,
    model: mujoco.MjModel,
    t: np.ndarray | None,
    pos: np.ndarray,
    quat: np.ndarray,
    timestep_s: float,
) -> None:
    """Each two-site spatial tendon as a barrel and a rod, per tf sample."""
    ends: list[tuple[np.ndarray, np.ndarray]] = []  # (base (T,3), rod end (T,3))
    lengths_min: list[float] = []
    radii: list[float] = []
    colors: list[np.ndarray] = []
    for i in range(model.ntendon):
        adr, num = int(model.tendon_adr[i]), int(model.tendon_num[i])
        types = model.wrap_type[adr : adr + num]
        if num != 2 or np.any(types != mujoco.mjtWrap.mjWRAP_SITE):
            continue  # only straight pin-to-pin cylinders are drawn
        pts = []
        for s in model.wrap_objid[adr : adr + num]:
            b = int(model.site_bodyid[s])
            local = model.site_pos[s].astype(np.float64)
            pts.append(pos[:, b] + _rotate(quat[:, b], local))
        ends.append((pts[0], pts[1]))
        length0 = float(np.linalg.norm(pts[1][0] - pts[0][0]))
        lo = float(model.tendon_range[i, 0]) if model.tendon_limited[i] else 0.6 * length0
        lengths_min.append(lo if lo > 0 else 0.6 * length0)
        radii.append(float(model.tendon_width[i]) or 0.03)
        colors.append(np.round(np.clip(model.tendon_rgba[i], 0, 1) * 255).astype(np.uint8))
    if not ends:
        return
    n_cyl = len(ends)
    base = np.stack([e[0] for e in ends], axis=1)  # (T, C, 3)
    rod = np.stack([e[1] for e in ends], axis=1)
    axis = rod - base
    length = np.linalg.norm(axis, axis=-1, keepdims=True)
    unit = np.divide(axis, length, out=np.zeros_like(axis), where=length > 0)
    barrel_end = base + unit * (_BARREL_FRACTION * np.asarray(lengths_min))[None, :, None]
    n_t = base.shape[0]
    parts = {
        "barrel": (np.stack([base, barrel_end], axis=2), radii, colors),
        "rod": (
            np.stack([barrel_end, rod], axis=2),
            [0.55 * r for r in radii],
            [np.array([225, 225, 230, 255], np.uint8)] * n_cyl,
        ),
    }
    for part, (strips, r, c) in parts.items():
        path = f"world/lift_cylinders/{part}"
        stream.log(path, rr.LineStrips3D.from_fields(radii=r, colors=c), static=True)
        flat = strips.reshape(n_t * n_cyl, 2, 3).astype(np.float32)
        if t is None:
            stream.log(path, rr.LineStrips3D.from_fields(strips=flat), static=True)
            continue
        rr.send_columns(
            path,
            indexes=_time_columns(t, timestep_s),
            columns=rr.LineStrips3D.columns(strips=flat).partition([n_cyl] * n_t),
            recording=stream,
        )


# --------------------------------------------------------------------------------------------
# Metadata, blueprint


def _metadata_values(metadata: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, text in metadata.items():
        try:
            out[key] = json.loads(text)
        except (json.JSONDecodeError, TypeError):
            out[key] = text
    return out


def _info_markdown(meta: dict[str, Any], path: str | None) -> str:
    name = meta.get("name", "run")
    lines = [f"# {name}", ""]
    if "description" in meta:
        lines += [str(meta["description"]), ""]
    if path:
        lines += [f"Recording: `{path}`", ""]
    for key in ("payload_kg", "seed", "duration_s", "controller", "ramp_s", "start_fraction"):
        if key in meta:
            lines.append(f"- **{key}**: {meta[key]}")
    for key in ("summary", "overrides", "parameters", "package_versions", "joystick"):
        if key in meta:
            lines += ["", f"## {key}", "", "```json", json.dumps(meta[key], indent=2), "```"]
    return "\n".join(lines)


def _title(meta: dict[str, Any]) -> str:
    name = str(meta.get("name", "run"))
    payload = meta.get("payload_kg")
    try:
        return f"{name}, payload {float(payload):g} kg"
    except (TypeError, ValueError):  # absent or not a number
        return name


def build_blueprint(title: str = "skidsteer") -> rrb.Blueprint:
    """3D view (events, run info and m_eq below it) beside a grid of time-series panels."""

    def ts(
        origin: str,
        name: str,
        contents: str | Sequence[str] = "$origin/**",
        legend: str = "LeftTop",
    ) -> rrb.View:
        return rrb.TimeSeriesView(
            origin=origin,
            contents=contents,
            name=name,
            plot_legend=rrb.PlotLegend(corner=legend),
        )

    spatial = rrb.Spatial3DView(
        origin="/world",
        name=title,
        eye_controls=rrb.EyeControls3D(
            position=_EYE_POSITION, look_target=_EYE_TARGET, eye_up=(0.0, 0.0, 1.0)
        ),
    )
    plots = rrb.Grid(
        ts(
            "/plots/dp",
            "dp = p_A - p_B: truth vs predicted [bar]",
            ["$origin/**", "- /plots/dp/baselines"],
            legend="RightBottom",
        ),
        ts("/plots/pressure", "pressures [bar]"),
        ts("/plots/quadrant", "quadrant"),
        ts("/plots/velocity", "velocity [m/s], command", ["$origin/**", "/plots/command/**"]),
        ts("/plots/displacement", "displacement [cm^3/rev]"),
        ts("/plots/load_force", "load force [kN]"),
        ts("/plots/phi", "boom angle [deg]"),
        ts(
            "/plots/dp",
            "dp: baselines vs truth [bar]",
            ["/plots/dp/truth", "/plots/dp/baselines", "/plots/dp/observer"],
            legend="RightBottom",
        ),
        grid_columns=2,
        name="plots",
    )
    left = rrb.Vertical(
        spatial,
        rrb.Tabs(
            rrb.TextLogView(origin="/events", name="events"),
            rrb.TextDocumentView(origin="/run", name="run info"),
            ts("/plots/m_eq", "equivalent mass [kg]"),
            ts("/plots/friction", "seal friction [N]"),
            ts("/plots/wheel_loads", "tyre ground forces [kN]"),
            ts("/plots/frame", "frame heave [mm], pitch [deg]"),
        ),
        row_shares=[3, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, plots, column_shares=[2, 3]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=SIM_TIME),
    )


# --------------------------------------------------------------------------------------------
# Entry points


def log_recording(
    stream: rr.RecordingStream, recording: Recording, *, source_path: str | None = None
) -> dict[str, int]:
    """Log all of ``recording`` to ``stream``; return rows per plot entity (for checks)."""
    meta = _metadata_values(recording.metadata)
    xml = recording.attachments.get(MJCF_ATTACHMENT)
    model = load_mjcf(xml) if xml is not None else None
    timestep_s = _timestep_s(model, recording.boom["t_s"])

    stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    stream.log(
        "run/info",
        rr.TextDocument(_info_markdown(meta, source_path), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )
    if model is not None:
        t, pos, quat, moving = _body_trajectories(model, recording)
        _log_bodies(stream, model, t, pos, quat, moving, timestep_s)
        _log_lift_cylinders(stream, model, t, pos, quat, timestep_s)
    rows = _log_plots(stream, recording, timestep_s)
    _log_events(stream, recording, timestep_s)
    return rows


def display_available() -> bool:
    """Whether a native viewer window can open here (macOS/Windows, or X11/Wayland set)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def recording_to_rerun(
    mcap_path: str | os.PathLike[str],
    *,
    rrd_path: str | os.PathLike[str] | None = None,
    spawn: bool = False,
    application_id: str = "skidsteer",
) -> Path | None:
    """Convert the MCAP recording ``mcap_path`` to Rerun; return the ``.rrd`` path or None.

    ``rrd_path``: save there (headless; written under a temporary name and renamed when
    complete).
    ``spawn``: open a native viewer and stream to it (needs a display). Both may be given.
    Raises ValueError if neither is, :class:`NoDisplayError` for ``spawn`` without a display.
    """
    if rrd_path is None and not spawn:
        raise ValueError(
            "nothing to do: pass rrd_path=... to save an .rrd (headless) or spawn=True to open "
            "the Rerun viewer"
        )
    if spawn and not display_available():
        raise NoDisplayError(
            "cannot open the Rerun viewer: no display (DISPLAY/WAYLAND_DISPLAY unset); save an "
            ".rrd instead (skidsteer view RUN.mcap --save RUN.rrd) and open it where a display "
            "exists (rerun RUN.rrd)"
        )
    recording = read_recording(mcap_path)
    meta = _metadata_values(recording.metadata)
    blueprint = build_blueprint(_title(meta))

    def convert(stream: rr.RecordingStream) -> None:
        stream.send_recording_name(_title(meta))
        props = {k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()}
        if props:
            stream.send_property("scenario", rr.AnyValues(**props))
        log_recording(stream, recording, source_path=str(mcap_path))

    if spawn:
        live = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        live.spawn(connect=False)
        live.set_sinks(rr.GrpcSink(), default_blueprint=blueprint)
        convert(live)
        live.flush()
        live.disconnect()
    if rrd_path is None:
        return None
    # Encoded in memory and written by this process: Rerun's own file sink blocks for good
    # when the disk is full at its first write, and leaves the file half-written.
    stream = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
    encoded = rr.binary_stream(recording=stream)
    stream.send_blueprint(blueprint, make_active=False, make_default=True)
    convert(stream)
    data = encoded.read(flush=True) or b""
    stream.disconnect()
    final = Path(rrd_path)
    with atomic_target(final) as partial, open(partial, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    return final


def view_recording(mcap_path: str | os.PathLike[str]) -> None:
    """Open ``mcap_path`` in a spawned viewer (``skidsteer run ... --view``, after the run)."""
    recording_to_rerun(mcap_path, spawn=True)
