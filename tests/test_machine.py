"""The multibody machine: model, payload, kinematics, m_eq (Eq. 4) and the gravity load."""

import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from skidsteer.machine.multibody import MODEL_XML, SCENE_XML, Machine, load_model

PAYLOADS_KG = [0.0, 200.0, 500.0, 840.0]


@pytest.fixture(scope="module", params=PAYLOADS_KG, ids=lambda p: f"{p:g}kg")
def machine(request):
    return Machine(request.param)


def test_meq_mujoco_equals_eq4_over_lift_range(machine):
    for op in machine.operating_points(13):
        assert op.m_eq_kg == pytest.approx(op.m_eq_eq4_kg, rel=0.01), op


def test_load_force_holds_the_boom_still(machine):
    m, d = machine.model, machine.data
    lo, hi = machine.lift_range_rad()
    for phi in np.linspace(lo, hi, 7):
        machine.pose(phi)
        d.ctrl[machine.lift_actuator_ids] = 0.0
        mujoco.mj_forward(m, d)
        free_fall = abs(d.qacc[machine.boom_dof_adr])
        assert free_fall > 1.0  # gravity alone accelerates it noticeably
        d.ctrl[machine.lift_actuator_ids] = machine.load_force_n() / 2.0
        mujoco.mj_forward(m, d)
        assert abs(d.qacc[machine.boom_dof_adr]) < 1e-6 * free_fall
        assert abs(d.qacc[machine.tilt_dof_adr]) < 1e-6 * free_fall


def test_gravity_torque_equals_mujoco_bias_at_rest(machine):
    lo, hi = machine.lift_range_rad()
    for phi in np.linspace(lo, hi, 5):
        machine.pose(phi)
        assert machine.gravity_torque_nm() == pytest.approx(
            machine.data.qfrc_bias[machine.boom_dof_adr], rel=1e-9
        )


def test_meq_and_load_force_grow_with_payload():
    machines = [Machine(p) for p in PAYLOADS_KG]
    lo, hi = machines[0].lift_range_rad()
    for phi in np.linspace(lo, hi, 9):
        ops = [mc.operating_point(phi) for mc in machines]
        assert all(b.m_eq_kg > a.m_eq_kg for a, b in zip(ops, ops[1:]))
        assert all(b.load_force_n > a.load_force_n > 0 for a, b in zip(ops, ops[1:]))
        assert all(b.j_d_kg_m2 > a.j_d_kg_m2 for a, b in zip(ops, ops[1:]))


def test_geometry_in_plausible_range():
    """DESIGN section 3: pivot about 1.3 m, bucket pin 0.2-0.35 m lowered and about 3.0 m raised,
    rotation 75-80 degrees, stroke 0.6-0.7 m, boom 200-350 kg, bucket 150-200 kg."""
    mc = Machine(0.0)
    lo, hi = mc.lift_range_rad()
    d = mc.data
    mc.pose(lo)
    pivot_z = d.site("boom_pivot_site").xpos[2]
    pin_low = d.site("bucket_pin_site").xpos[2]
    mc.pose(hi)
    pin_high = d.site("bucket_pin_site").xpos[2]
    assert 1.2 <= pivot_z <= 1.4
    assert 0.2 <= pin_low <= 0.35
    assert 2.8 <= pin_high <= 3.2
    assert 75.0 <= math.degrees(hi - lo) <= 81.0
    assert 0.6 <= mc.stroke_m <= 0.7
    assert 200.0 <= mc.model.body("boom").mass[0] <= 350.0
    assert 150.0 <= mc.model.body("bucket").mass[0] <= 200.0


def test_extension_spans_the_stroke():
    mc = Machine(0.0)
    lo, hi = mc.lift_range_rad()
    assert mc.operating_point(lo).extension_m == pytest.approx(0.0, abs=1e-9)
    assert mc.operating_point(hi).extension_m == pytest.approx(mc.stroke_m, abs=1e-9)


def test_dphi_dx_matches_finite_difference():
    mc = Machine(0.0)
    for phi in (-0.3, 0.2, 0.7):
        h = 1e-6
        dx = mc.cylinder_length_at(phi + h) - mc.cylinder_length_at(phi - h)
        assert mc.operating_point(phi).dphi_dx_rad_per_m == pytest.approx(2 * h / dx, rel=1e-6)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), 5000.0, "heavy"])
def test_bad_payload_rejected(bad):
    with pytest.raises(ValueError, match=r"payload_kg=.*allowed"):
        load_model(bad)


@pytest.mark.parametrize("path", [MODEL_XML, SCENE_XML])
def test_model_steps_under_random_forces_without_warnings(path):
    model = mujoco.MjModel.from_xml_path(str(path))
    mc = Machine(840.0)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.keyframe("home").id)
    rng = np.random.default_rng(0)
    lift = [model.actuator(n).id for n in ("lift_left", "lift_right")]
    for _ in range(int(1.0 / model.opt.timestep)):
        data.ctrl[lift] = rng.uniform(0.0, 0.6 * mc.load_force_n() * 2.0)
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    assert not any(w.number for w in data.warning), [w.number for w in data.warning]


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "skidsteer.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_info_json():
    out = _cli("info", "--payload-kg", "500", "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["payload_kg"] == 500.0
    assert info["area_ratio"] == pytest.approx(0.64)
    assert info["piston_area_m2"] == pytest.approx(2 * math.pi / 4 * 0.0635**2)
    assert info["stroke_m"] == pytest.approx(0.63)
    ops = info["operating_points"]
    assert len(ops) >= 9
    keys = {
        "phi_rad",
        "extension_m",
        "dphi_dx_rad_per_m",
        "j_d_kg_m2",
        "m_eq_kg",
        "m_eq_eq4_kg",
        "load_force_n",
    }
    assert all(set(op) == keys for op in ops)
    assert all(op["m_eq_kg"] == pytest.approx(op["m_eq_eq4_kg"], rel=0.01) for op in ops)


@pytest.mark.parametrize(
    "args",
    [
        ["info", "--payload-kg", "-5"],
        ["info", "--payload-kg", "x"],
        ["info", "--payload-kg", "nan"],
        ["nosuch"],
    ],
)
def test_cli_bad_arguments_exit_2_one_line(args):
    out = _cli(*args)
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "Traceback" not in out.stderr
