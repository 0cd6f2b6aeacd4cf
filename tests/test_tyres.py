"""The frame on its tyres: static wheel loads, the tyre law, the settled start, the records."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from skidsteer.machine.multibody import (
    TYRES,
    Machine,
    load_model,
    model_parameters,
    settle_frame,
    tyre_coefficients,
    tyre_force_n,
)
from skidsteer.machine.plant import Plant


def _weight_and_cog(machine: Machine) -> tuple[float, float]:
    """The whole machine's weight (N) and its centre of gravity's world x (m)."""
    m, d = machine.model, machine.data
    frame = m.body("frame").id
    return float(-m.opt.gravity[2] * m.body_subtreemass[frame]), float(d.subtree_com[frame, 0])


def _axle_x(machine: Machine, wheel: str) -> float:
    """World x of a wheel's axle: a rolling tyre's contact lies below it."""
    return float(machine.data.geom_xpos[machine.model.geom(wheel).id, 0])


@pytest.mark.parametrize("payload_kg", [0.0, 840.0, 1680.0])
@pytest.mark.parametrize("where", [0.0, 0.5, 1.0])
def test_parked_wheel_loads_sum_to_the_weight_and_split_by_moments(
    payload_kg: float, where: float
) -> None:
    """MuJoCo's tyre forces of the parked machine (settled on its tyres, at rest): they carry
    its weight, and the front/rear split is the moment balance about the rear contact (the
    centre of gravity from MuJoCo's subtree centre, the contacts below the axles)."""
    machine = Machine(payload_kg)
    lo, hi = machine.lift_range_rad()
    machine.pose(lo + where * (hi - lo))
    loads = machine.tyre_forces_n()
    weight, x_cg = _weight_and_cog(machine)
    x_front, x_rear = _axle_x(machine, "wheel_fl"), _axle_x(machine, "wheel_rl")
    # left and right alike: the machine and its loads are symmetric in y
    assert loads[0] == loads[1] and loads[2] == loads[3]
    assert loads.sum() == pytest.approx(weight, rel=5e-3)
    front_expected = weight * (x_cg - x_rear) / (x_front - x_rear)
    # within 1e-3 of the weight: the tyre tendons are linear in pitch (cos(pitch) ~ 1 - 5e-4)
    assert loads[0] + loads[1] == pytest.approx(front_expected, abs=1e-3 * weight)
    assert loads[2] + loads[3] == pytest.approx(weight - front_expected, abs=1e-3 * weight)
    assert np.all(loads > 0.0)  # parked: every wheel on the ground


def test_settled_frame_deflects_each_tyre_by_its_static_deflection() -> None:
    """At rest each tyre is deflected by exactly its load over its stiffness (no sinking
    beyond it), and the settle's residual is nil: the machine at rest stays at rest."""
    machine = Machine(840.0)
    lo, hi = machine.lift_range_rad()
    machine.pose(0.5 * (lo + hi))
    m, d = machine.model, machine.data
    k = machine.tyre_stiffness_n_per_m()
    loads = machine.tyre_forces_n()
    for name, load in zip(TYRES, loads):
        tendon = m.tendon(name).id
        deflection = -float(d.ten_length[tendon])
        assert deflection == pytest.approx(load / k, rel=1e-12)
        assert 0.0 < deflection < 0.05  # a tyre squashed by centimetres, not its section
    frame_dofs = machine.frame_dof_adr
    residual = (d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias)[frame_dofs]
    assert np.abs(residual).max() < 1e-6 * loads.sum()


def test_tyre_law_is_one_sided_kelvin_voigt_and_matches_mujoco() -> None:
    """force = max(0, -k L - c dL/dt): MuJoCo's actuator force and the recorded law agree at
    deflected, rebounding and lifted states; a lifted, resting tyre carries nothing."""
    machine = Machine(0.0)
    m, d = machine.model, machine.data
    act = machine.tyre_actuator_ids[0]
    heave_dof, pitch_dof = machine.frame_dof_adr[1], machine.frame_dof_adr[2]
    k, c = machine.tyre_stiffness_n_per_m(), machine.tyre_damping_n_s_per_m()
    heave_coef, pitch_coef = tyre_coefficients(m, int(m.actuator_trnid[act, 0]))
    assert heave_coef == 1.0
    for heave, pitch, heave_v in (
        (-0.01, 0.002, 0.0),
        (-0.01, 0.0, 0.3),
        (-0.01, 0.0, -0.3),
        (0.004, 0.0, 0.0),
        (0.004, 0.0, 1.0),
    ):
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[heave_dof], d.qpos[pitch_dof], d.qvel[heave_dof] = heave, pitch, heave_v
        mujoco.mj_forward(m, d)
        length = heave + pitch_coef * pitch
        expected = max(0.0, -k * length - c * heave_v)
        assert d.actuator_force[act] == pytest.approx(expected, rel=1e-12, abs=1e-9)
        law = tyre_force_n(length, heave_v, m.actuator_biasprm[act], m.actuator_forcerange[act])
        assert float(law) == pytest.approx(expected, rel=1e-12, abs=1e-9)
        if length > 0.0 and heave_v >= 0.0:
            assert d.actuator_force[act] == 0.0


def test_tyre_stiffness_sets_the_heave_frequency() -> None:
    """The parked machine's heave and pitch modes from MuJoCo's mass matrix and the tyre
    stiffness: the heave-pitch eigenfrequencies lie around sqrt(4 k / m)."""
    machine = Machine(0.0)
    lo, _ = machine.lift_range_rad()
    machine.pose(lo)
    m, d = machine.model, machine.data
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    dofs = machine.frame_dof_adr[1:]
    # boom held by its cylinder, bucket by its servo: the machine as one rigid body
    mass = full[np.ix_(dofs, dofs)]
    k = machine.tyre_stiffness_n_per_m()
    x_f = tyre_coefficients(m, int(m.actuator_trnid[machine.tyre_actuator_ids[0], 0]))[1]
    x_r = tyre_coefficients(m, int(m.actuator_trnid[machine.tyre_actuator_ids[2], 0]))[1]
    stiff = 2.0 * k * np.array([[2.0, x_f + x_r], [x_f + x_r, x_f**2 + x_r**2]])
    omega = np.sqrt(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real)
    total = float(m.body_subtreemass[m.body("frame").id])
    heave_only = math.sqrt(4.0 * k / total)
    assert omega.min() < heave_only * 1.01 or omega.max() > heave_only * 0.99
    assert 2.0 < omega.min() / (2 * math.pi) < 10.0  # Hz: a loader bouncing on its tyres


def test_settle_is_deterministic_and_fleet_wide() -> None:
    """Two settles from any start give the same bits; every machine of a fleet settles to
    its own machine's pose."""
    from skidsteer.machine.fleet import Fleet

    one = Machine(420.0)
    one.pose(0.1)
    a = one.data.qpos.copy()
    one.data.qpos[:] = 0.3
    one.pose(0.1)
    np.testing.assert_array_equal(one.data.qpos, a)
    fleet = Fleet([0.0, 420.0], 1e-3)
    fleet.pose(0.1)
    assert fleet.data.qpos[fleet.heave_qpos[1]] == pytest.approx(one.frame_heave_m(), abs=1e-12)
    assert fleet.data.qpos[fleet.pitch_qpos[1]] == pytest.approx(one.frame_pitch_rad(), abs=1e-12)
    settle_frame(one.model, one.data, one.frame_qpos_adr[1], one.frame_qpos_adr[2])
    np.testing.assert_allclose(one.data.qpos, a, rtol=0, atol=1e-12)


def test_hold_run_does_not_bounce_and_records_the_frame() -> None:
    """A hold run starts on settled tyres: heave moves by micrometres (the boom's creep), the
    recorded tyre forces sum to the weight, and the frame's pose goes to /tf."""
    from skidsteer.run.simulation import simulate

    run = simulate("hold", payload_kg=300.0)
    b = run.boom
    # unsettled, the frame would drop by its static deflection (12 mm) and ring about the
    # rest (a swing of twice it); settled, it follows only the boom's small sag and creep
    static_deflection = -b["frame_heave_m"][0]
    assert static_deflection > 5e-3
    assert np.ptp(b["frame_heave_m"]) < 0.02 * static_deflection
    total = sum(b[f"{t}_force_n"] for t in TYRES)
    m = load_model(300.0)
    weight = -m.opt.gravity[2] * m.body_subtreemass[m.body("frame").id]
    assert total[0] == pytest.approx(weight, rel=1e-9)  # at rest: the weight exactly
    # then the boom's sag (its momentum changes) moves them by < 1 %; on average the weight
    assert total.mean() == pytest.approx(weight, rel=1e-3)
    assert np.abs(total / weight - 1.0).max() < 0.01
    # the recorded load force is gravity about the pivot where the frame holds it now
    machine = Machine(300.0)
    machine.pose(float(b["phi_rad"][0]))
    assert b["load_force_n"][0] == pytest.approx(machine.load_force_n(), rel=1e-9)
    assert "frame" in run.tf_bodies
    j = list(run.tf_bodies).index("frame")
    # the frame's origin (on the ground, 0.39 m below the pitch axis) moves with the heave
    heave_at_tf = np.interp(run.tf_t_s, b["t_s"], b["frame_heave_m"])
    np.testing.assert_allclose(run.tf_pos[:, j, 2], heave_at_tf, rtol=0, atol=5e-5)


def test_model_parameters_are_the_mjcf_values() -> None:
    rows = {r.name: r for r in model_parameters()}
    m = load_model(0.0)
    assert rows["model.frame_mass_kg"].value == m.body_mass[m.body("frame").id]
    assert (
        rows["model.tyre_stiffness_n_per_m"].value
        == -m.actuator_biasprm[m.actuator("tyre_fl").id, 1]
    )
    for r in rows.values():
        assert r.source and r.allowed
    # the damping is what its source says: ratio 0.1 at the empty corner mass
    k = rows["model.tyre_stiffness_n_per_m"].value
    corner = rows["model.machine_mass_empty_kg"].value / 4.0
    assert rows["model.tyre_damping_n_s_per_m"].value == pytest.approx(
        2 * 0.1 * math.sqrt(k * corner), rel=0.01
    )


@pytest.mark.parametrize("payload_kg", [45.0, 300.0, 700.0])
def test_holding_pressure_on_tyres_against_mujocos_inverse_dynamics(payload_kg: float) -> None:
    """Sealed (no leakage), 3 s at rest on the tyres: A_p (p_A - alpha p_B) is the cylinder
    force MuJoCo's inverse dynamics needs to hold the boom at its pose, within 1 %. The frame
    needs no holding for it: at rest its DOFs balance on the tyres, and the boom DOF's
    qfrc_inverse (qacc = qvel = 0) is the static torque with the frame where it stands."""
    from hydraulics.circuit import P_A, P_B, HydraulicParams

    params = HydraulicParams()
    for name in (
        "pump.cross_port_leakage_m3_s_pa",
        "pump.case_drain_m3_s_pa",
        "cylinder.internal_leakage_m3_s_pa",
    ):
        params = params.with_override(f"hydraulics.{name}", 0.0)
    cyl = params.cylinder
    with Plant(payload_kg, params, phi0_rad=0.3, native=True) as plant:
        for _ in range(3000):  # sealed, the boom rings on its oil springs for a while
            plant.step(0.0)
        s = np.array(plant.state)
        m, d, machine = plant.model, plant.data, plant.machine
        phi = machine.boom_angle_rad()
        held = mujoco.MjData(m)
        held.qpos[:] = d.qpos
        mujoco.mj_inverse(m, held)
        torque = held.qfrc_inverse[machine.boom_dof_adr]
        h = 1e-5
        arm = (machine.cylinder_length_at(phi + h) - machine.cylinder_length_at(phi - h)) / (2 * h)
        # the frame's DOFs: what the tyres give is what holding it at rest takes
        frame = machine.frame_dof_adr[1:]
        weight = float(-m.body_subtreemass[m.body("frame").id] * m.opt.gravity[2])
        tyres = d.qfrc_actuator[frame]
        np.testing.assert_allclose(tyres, held.qfrc_inverse[frame], rtol=0, atol=1e-2 * weight)
    force = torque / arm
    pressure_force = cyl.piston_area_m2 * (s[P_A] - cyl.area_ratio * s[P_B])
    assert pressure_force == pytest.approx(force, rel=0.01)
