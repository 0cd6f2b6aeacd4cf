"""Would the tests notice a wrong coefficient or a wrong line? One-line mutations of the
physics, the control laws and the studies, each run against the unit and property tests in a
temporary copy of the project.

    python benchmarks/mutation_check.py [--only NAME ...] [--with-reference-runs]

Each mutation replaces one exact piece of one file (it must occur exactly once) in a copy of
``hydraulics/``, ``observer/``, ``skidsteer/``, ``models/`` and ``tests/``, then runs the
listed tests there (``pytest -x``, the copy first on ``PYTHONPATH``, numba's cache in the
copy's own temporary directory, so every mutant compiles afresh), after a control run of the
unmutated copy on the same tests. A mutation is *caught* when an assertion fails, *broken* when
the code only raises (an error, not physics, stopped it), *escaped* when all pass; the table
gives the test that caught it and its assertion's message (the measured value against the
limit). The reference runs (``tests/test_reference_runs.py``) are left out unless asked for:
the point is that a unit or property test catches each one, not only the system-level
regression. The mutated files are named in :data:`FILES`, one place to update when a module
moves. Runs on demand (numba compiles afresh in each copy: the circuit's mutations take a
minute or more each, the others seconds), one pytest at a time at low priority, never inside
pytest.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

ROOT = Path(__file__).resolve().parent.parent
COPIED = ("hydraulics", "observer", "skidsteer", "models", "tests")

#: Every mutated file, by a short name: the one place to change when a module moves.
FILES = {
    "cylinder": "hydraulics/cylinder.py",
    "valves": "hydraulics/valves.py",
    "circuit": "hydraulics/circuit.py",
    "charge": "hydraulics/charge.py",
    "fluid": "hydraulics/fluid.py",
    "friction": "hydraulics/friction.py",
    "energy": "skidsteer/run/energy.py",
    "control": "skidsteer/run/control.py",
    "controller": "skidsteer/run/controller.py",
    "practitioners": "skidsteer/run/practitioners.py",
    "design_map": "skidsteer/studies/design_map.py",
    "roc": "skidsteer/studies/roc.py",
    "linear_model": "observer/linear_model.py",
    "predictive": "observer/predictive.py",
    "identification": "observer/identification.py",
    "alarms": "observer/alarms.py",
    "scoring": "observer/scoring.py",
    "control_callback": "skidsteer/run/control_callback.py",
    "pole_placement": "observer/pole_placement.py",
    "cli": "skidsteer/cli/__init__.py",
    "simulation": "skidsteer/run/simulation.py",
    "cli_studies": "skidsteer/cli/studies.py",
}

CIRCUIT_TESTS = (
    "tests/test_independent_values.py",
    "tests/test_circuit_physics.py",
    # the compiled kernel repeats the components' equations: these hold the two equal
    "tests/test_batch.py::test_kernel_right_hand_side_is_derivatives",
    "tests/test_batch.py::test_force_kernel_is_cylinder_force",
)
OBSERVER_TESTS = ("tests/test_independent_values.py", "tests/test_observer.py")
IDENTIFICATION_TESTS = ("tests/test_unit_identification.py",)
DESIGN_MAP_TESTS = ("tests/test_unit_design_map.py",)
ROC_TESTS = ("tests/test_unit_roc.py",)
VALVE_TESTS = ("tests/test_unit_valves.py",)
# the compiled kernel's copy of the valve is held to the components' functions by this one
VALVE_KERNEL_TESTS = VALVE_TESTS + (
    "tests/test_batch.py::test_kernel_right_hand_side_is_derivatives",
)
CONTROL_TESTS = ("tests/test_unit_control.py",)
PRACTITIONER_TESTS = ("tests/test_practitioners.py",)
INTERFACE_TESTS = ("tests/test_controller_interface.py",)
ALARM_TESTS = ("tests/test_unit_alarms.py",)
PUMP_TESTS = ("tests/test_pump_limits.py", "tests/test_independent_values.py")
LEAD_TESTS = ("tests/test_lead.py",)
ANTI_WINDUP_TESTS = ("tests/test_operators.py",)
JACOBIAN_TESTS = ("tests/test_jacobian.py",)
STEP_ERROR_TESTS = ("tests/test_step_error.py",)
CALLBACK_TESTS = ("tests/test_control_sample.py",)
DESIGN_TESTS = ("tests/test_pole_placement.py",)
HELP_TESTS = (
    "tests/test_runs.py::test_the_help_imports_no_physics_and_the_program_skips_mujoco_s_gl",
)


@dataclass(frozen=True)
class Mutation:
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTATIONS = (
    Mutation(
        "alpha x 1.2 (Eq. 2)",
        FILES["cylinder"],
        "return 1.0 - (self.rod_m / self.bore_m) ** 2",
        "return 1.2 * (1.0 - (self.rod_m / self.bore_m) ** 2)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pilot ratio 3.5 -> 4.2",
        FILES["valves"],
        '3.5, "-", "DESIGN section 4: pilot ratio',
        '4.2, "-", "DESIGN section 4: pilot ratio',
        CIRCUIT_TESTS,
    ),
    Mutation(
        "cracking pressure counted twice",
        FILES["valves"],
        "- p_line_pa - cv.cracking_pa) / cv.spring_span_pa",
        "- p_line_pa - 2.0 * cv.cracking_pa) / cv.spring_span_pa",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "cracking pressure counted twice (compiled kernel)",
        FILES["circuit"],
        "y_chk = (pl - p - c[_CRACK]) * c[_INV_SPAN]",
        "y_chk = (pl - p - 2.0 * c[_CRACK]) * c[_INV_SPAN]",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pilot ratio x 1.2 (compiled kernel)",
        FILES["circuit"],
        "pl + (contact + stops) * c[_INV_PILOT]",
        "pl + (contact + stops) * 1.2 * c[_INV_PILOT]",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "seal friction smoothed over the Stribeck velocity (compiled kernel)",
        FILES["circuit"],
        "stribeck * tanh(v / c[_V_C]) + c[_C_V] * v",
        "stribeck * tanh(v / c[_V_ST]) + c[_C_V] * v",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "relief conductance x 2",
        FILES["valves"],
        "return rv.conductance_m3_s_pa * np.asarray(opening_pa)",
        "return 2.0 * rv.conductance_m3_s_pa * np.asarray(opening_pa)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pilot damping orifice 0.8 -> 1.2 mm",
        FILES["valves"],
        "        0.8e-3,\n",
        "        1.2e-3,\n",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "accumulator precharge 14 -> 8 bar",
        FILES["charge"],
        '        14e5, "Pa (gauge)"',
        '        8e5, "Pa (gauge)"',
        CIRCUIT_TESTS,
    ),
    Mutation(
        "cylinder force without alpha (Eq. 3, compiled kernel)",
        FILES["circuit"],
        "return c[_AP] * (pa - c[_ALPHA] * pb) - (",
        "return c[_AP] * (pa - pb) - (",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pump delivers 0.9 n V (Eq. 9, compiled kernel)",
        FILES["circuit"],
        "q_pump = c[_N] * V * where(V >= 0.0, rb, ra)",
        "q_pump = 0.9 * c[_N] * V * where(V >= 0.0, rb, ra)",
        CIRCUIT_TESTS + ("tests/test_batch.py",),
    ),
    Mutation(
        "pump draws from its outlet (upstream density swapped, flows())",
        FILES["circuit"],
        "disp * np.where(disp >= 0.0, r_b, r_a)",
        "disp * np.where(disp >= 0.0, r_a, r_b)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "entrained air x 2 (compiled kernel)",
        FILES["circuit"],
        "gas = c[_AIR_ATM] / p_abs\n        vol = e + gas",
        "gas = 2.0 * c[_AIR_ATM] / p_abs\n        vol = e + gas",
        ("tests/test_batch.py",),
    ),
    Mutation(
        "entrained air x 2 (fluid.py)",
        FILES["fluid"],
        "gas = a * ATMOSPHERE_PA / (p + ATMOSPHERE_PA)",
        "gas = 2.0 * a * ATMOSPHERE_PA / (p + ATMOSPHERE_PA)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "charge pump back to 8 cm^3/rev",
        FILES["charge"],
        "        12.6e-6,\n",
        "        8e-6,\n",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "seal friction: viscous term with the wrong sign",
        FILES["friction"],
        "np.tanh(v / fr.coulomb_velocity_mps) + fr.viscous_n_s_m * v",
        "np.tanh(v / fr.coulomb_velocity_mps) - fr.viscous_n_s_m * v",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "energy: check-valve loss x 1.2",
        FILES["energy"],
        "t_s, q.pocv_l_to_a * (w_l - w_a) + q.pocv_l_to_b * (w_l - w_b)",
        "t_s, 1.2 * (q.pocv_l_to_a * (w_l - w_a) + q.pocv_l_to_b * (w_l - w_b))",
        ("tests/test_independent_values.py",),
    ),
    Mutation(
        "Eq. 13 erratum undone: F[2, 0] = n",
        FILES["linear_model"],
        "[n / c_a, -a_p / c_a, -k_li / c_a, k_li / c_a],",
        "[n, -a_p / c_a, -k_li / c_a, k_li / c_a],",
        ("tests/test_linear_model.py",),
    ),
    Mutation(
        "observer gain L x 1.2 (Eq. 19)",
        FILES["predictive"],
        "L = s_x @ l_s @ np.linalg.inv(s_y)",
        "L = 1.2 * (s_x @ l_s @ np.linalg.inv(s_y))",
        OBSERVER_TESTS,
    ),
    Mutation(
        "Eq. 20 predictor one power short",
        FILES["predictive"],
        "blocks = [powers[n - 1]]",
        "blocks = [powers[n - 2]]",
        OBSERVER_TESTS,
    ),
    Mutation(
        "Eq. 22 load weighting without alpha",
        FILES["predictive"],
        "-hydraulics.cylinder.area_ratio * a_p,",
        "-a_p,",
        OBSERVER_TESTS,
    ),
    Mutation(
        "Eq. 23 half-sample correction with the wrong sign",
        FILES["predictive"],
        "ki * (T * integral - 0.5 * T * f_err)",
        "ki * (T * integral + 0.5 * T * f_err)",
        OBSERVER_TESTS,
    ),
    Mutation(
        "a tyre that pulls (no lower force clamp)",
        "models/skidsteer.xml",
        'forcerange="0 1e7"',
        'forcerange="-1e7 1e7"',
        ("tests/test_tyres.py",),
    ),
    Mutation(
        "tyre law's damping with the wrong sign",
        "skidsteer/machine/multibody.py",
        "biasprm[0] + biasprm[1] * np.asarray(length_m) + biasprm[2] * np.asarray(velocity_mps)",
        "biasprm[0] + biasprm[1] * np.asarray(length_m) - biasprm[2] * np.asarray(velocity_mps)",
        ("tests/test_tyres.py",),
    ),
    Mutation(
        "front tyre's moment arm 0.5 -> 0.55 m",
        "models/skidsteer.xml",
        '<fixed name="tyre_fl"><joint joint="frame_heave" coef="1"/>'
        '<joint joint="frame_pitch" coef="0.5"/>',
        '<fixed name="tyre_fl"><joint joint="frame_heave" coef="1"/>'
        '<joint joint="frame_pitch" coef="0.55"/>',
        ("tests/test_tyres.py",),
    ),
    Mutation(
        "a run starts on undeflected tyres (no settle)",
        "skidsteer/machine/multibody.py",
        "    settle_frame(m, d, heave_qpos, pitch_qpos)",
        "    mujoco.mj_forward(m, d)",
        ("tests/test_tyres.py",),
    ),
    Mutation(
        "tyre damping loss not squared in the rate",
        "skidsteer/machine/fleet.py",
        "-m.actuator_biasprm[act, 2] * rate * rate",
        "-m.actuator_biasprm[act, 2] * rate",
        ("tests/test_control.py::test_energy_balance_closes",),
    ),
    Mutation(
        "gravity torque about the welded pivot (the anchor at t = end)",
        "skidsteer/machine/fleet.py",
        "lever = subtree_com[i] - anchor[i]",
        "lever = subtree_com[i] - d.xanchor[joint]",
        ("tests/test_tyres.py",),
    ),
    # -- identification: the model it fits, its standard errors
    Mutation(
        "identification: rod-side chamber without alpha (Eq. 8 at x)",
        FILES["identification"],
        "vol_b = cyl.line_volume_m3 + alpha * a_p * (cyl.stroke_m - x_w)",
        "vol_b = cyl.line_volume_m3 + a_p * (cyl.stroke_m - x_w)",
        IDENTIFICATION_TESTS,
    ),
    Mutation(
        "identification: cap-side chamber measured from the other end (Eq. 7 at x)",
        FILES["identification"],
        "vol_a = cyl.line_volume_m3 + a_p * x_w",
        "vol_a = cyl.line_volume_m3 + a_p * (cyl.stroke_m - x_w)",
        IDENTIFICATION_TESTS,
    ),
    Mutation(
        "identification: chambers at mid-stroke, not at the window's position",
        FILES["identification"],
        "x_w = np.clip(np.mean(self.y[:, :, 3], axis=1), 0.0, cyl.stroke_m)",
        "x_w = np.full(len(starts), 0.5 * cyl.stroke_m)",
        IDENTIFICATION_TESTS,
    ),
    Mutation(
        "identification: s^2 without the degrees of freedom (RSS / n)",
        FILES["identification"],
        "s2 = float(r @ r) / max(n_res - n_par, 1)",
        "s2 = float(r @ r) / max(n_res, 1)",
        IDENTIFICATION_TESTS,
    ),
    Mutation(
        "identification: sandwich without the G / (G - 1) correction",
        FILES["identification"],
        "meat = g.T @ g * prob.nw / max(prob.nw - 1, 1)",
        "meat = g.T @ g",
        IDENTIFICATION_TESTS,
    ),
    Mutation(
        "identification: sandwich with the bread on one side",
        FILES["identification"],
        "cov = (jtj_inv @ meat @ jtj_inv)[:5, :5]",
        "cov = (jtj_inv @ jtj_inv @ meat)[:5, :5]",
        IDENTIFICATION_TESTS,
    ),
    # -- the design map's boundary
    Mutation(
        "design map: heaviest oscillating payload taken as a prefix's",
        FILES["design_map"],
        "last = grid[hits[-1]]",
        "last = grid[len(hits) - 1]",
        DESIGN_MAP_TESTS,
    ),
    Mutation(
        "design map: payloads read in the given order, not sorted",
        FILES["design_map"],
        '["oscillating"] for i in order]',
        '["oscillating"] for i in range(len(pays))]',
        DESIGN_MAP_TESTS,
    ),
    Mutation(
        "design map: boundary at the next payload, not half-way",
        FILES["design_map"],
        "edge = 0.5 * (last + grid[hits[-1] + 1])",
        "edge = grid[hits[-1] + 1]",
        DESIGN_MAP_TESTS,
    ),
    # -- the ROC's replay of the alarms
    Mutation(
        "ROC: observer replayed without its noise term",
        FILES["roc"],
        "z=op.alarm_noise_z,",
        "z=0.0,",
        ROC_TESTS,
    ),
    Mutation(
        "ROC: observer's noise of the two sides swapped",
        FILES["roc"],
        "sigma_pa=rec.sigma,",
        "sigma_pa=rec.sigma[::-1],",
        ROC_TESTS,
    ),
    Mutation(
        "ROC: noise of dp >= 0 taken over all samples",
        FILES["roc"],
        'np.max(np.where(dp >= 0.0, o["dp_pred_sigma_pa"], 0.0), initial=0.0)',
        'np.max(o["dp_pred_sigma_pa"], initial=0.0)',
        ROC_TESTS,
    ),
    Mutation(
        # (not its release or hold: on the test's run every episode of the paper's form ends
        # at a crossing, so its replay is the same with the observer's release or hold)
        "ROC: paper's form replayed unarmed",
        FILES["roc"],
        "arm_pa=op.alarm_arm_pa,",
        "arm_pa=0.0,",
        ROC_TESTS,
    ),
    # -- the check valve's flow law
    Mutation(
        "check valve: curtain area without the lift (pi d^2)",
        FILES["valves"],
        "curtain = math.pi * self.seat_diameter_m**2 * self.max_lift_fraction",
        "curtain = math.pi * self.seat_diameter_m**2",
        VALVE_KERNEL_TESTS,
    ),
    Mutation(
        "check valve: orifice law sqrt(dp / rho), the 2 lost",
        FILES["valves"],
        "return self.discharge_coefficient * curtain * math.sqrt(2.0 / density_kg_m3)",
        "return self.discharge_coefficient * curtain * math.sqrt(1.0 / density_kg_m3)",
        VALVE_KERNEL_TESTS,
    ),
    Mutation(
        "check valve: flow with the open fraction squared",
        FILES["valves"],
        "return open_fraction(lift) * orifice_flow(",
        "return open_fraction(lift) ** 2 * orifice_flow(",
        VALVE_KERNEL_TESTS,
    ),
    Mutation(
        "orifice law: laminar rounding over 2 p_lam",
        FILES["valves"],
        "return dp / np.sqrt(np.sqrt(dp * dp + laminar_pa * laminar_pa))",
        "return dp / np.sqrt(np.sqrt(dp * dp + 4.0 * laminar_pa * laminar_pa))",
        VALVE_KERNEL_TESTS,
    ),
    Mutation(
        "check valve: flow x 0.9 (compiled kernel)",
        FILES["circuit"],
        "flow = opening * c[_KV] * d / sqrt(sqrt(d * d + c[_LAM2]))",
        "flow = 0.9 * opening * c[_KV] * d / sqrt(sqrt(d * d + c[_LAM2]))",
        VALVE_KERNEL_TESTS,
    ),
    # -- the predictive governor
    Mutation(
        "governor: III mapping V_d / alpha (Eq. 1 inverted)",
        FILES["control"],
        "out = alpha * planned_m3",
        "out = planned_m3 / alpha",
        CONTROL_TESTS,
    ),
    Mutation(
        "governor: III mapping left without dividing by alpha",
        FILES["control"],
        "out = planned_m3 / alpha",
        "out = planned_m3",
        CONTROL_TESTS,
    ),
    Mutation(
        "governor: plan in III divided by alpha",
        FILES["control"],
        "out[j] = alpha * cmd if cmd < 0.0 and mode_iii else cmd",
        "out[j] = cmd / alpha if cmd < 0.0 and mode_iii else cmd",
        CONTROL_TESTS,
    ),
    Mutation(
        "governor: acceleration limit without the Coulomb friction",
        FILES["control"],
        "acc = (load_n - f_c - c_v * speed - hold_n) / mass_kg",
        "acc = (load_n - c_v * speed - hold_n) / mass_kg",
        CONTROL_TESTS,
    ),
    Mutation(
        "governor: viscous friction with the wrong sign",
        FILES["control"],
        "acc = (load_n - f_c - c_v * speed - hold_n) / mass_kg",
        "acc = (load_n - f_c + c_v * speed - hold_n) / mass_kg",
        CONTROL_TESTS,
    ),
    Mutation(
        "governor: hold on the rod side with alpha, not 1 - alpha",
        FILES["control"],
        "hold_n = a_p * (floor + (1.0 - alpha) * p_low_pa)",
        "hold_n = a_p * (floor + alpha * p_low_pa)",
        CONTROL_TESTS,
    ),
    Mutation(
        "governor: acceleration limit not scaled down",
        FILES["control"],
        "acc = max(acc * st[PC_SCALE], acc_min)",
        "acc = max(acc, acc_min)",
        CONTROL_TESTS,
    ),
    # -- the controller interface and the practitioners' controllers
    Mutation(
        "interface: commands not limited to V_max",
        FILES["controller"],
        "return np.minimum(np.maximum(u, -vmax), vmax)",
        "return u",
        INTERFACE_TESTS,
    ),
    Mutation(
        "cross-port leak: Merritt's damping rule without its factor 2",
        FILES["practitioners"],
        "k_ce = 2.0 * self.zeta * a_a * a_a / math.sqrt(k_h * DESIGN_M_EQ_KG)",
        "k_ce = self.zeta * a_a * a_a / math.sqrt(k_h * DESIGN_M_EQ_KG)",
        PRACTITIONER_TESTS,
    ),
    Mutation(
        "cross-port leak: oil stiffness without the rod side",
        FILES["practitioners"],
        "k_h = hp.bulk_modulus_pa * (a_a * a_a / float(v_a) + a_b * a_b / float(v_b))",
        "k_h = hp.bulk_modulus_pa * (a_a * a_a / float(v_a))",
        PRACTITIONER_TESTS,
    ),
    Mutation(
        "pressure PI: integral time of one resonance period, not four",
        FILES["practitioners"],
        "self.ti_s = 4.0 * 2.0 * math.pi / omega",
        "self.ti_s = 2.0 * math.pi / omega",
        PRACTITIONER_TESTS,
    ),
    Mutation(
        "slope governor: the slope extrapolated backwards",
        FILES["practitioners"],
        "dp_ext = dp + self.horizon_s * self.slope",
        "dp_ext = dp - self.horizon_s * self.slope",
        PRACTITIONER_TESTS,
    ),
    # -- the alarm's episode rules and the scoring
    Mutation(
        "alarm: a crossing ends the episode only once the prediction clears",
        FILES["alarms"],
        "if armed and sign != side:",
        "if armed and sign != side and s >= level:",
        ALARM_TESTS,
    ),
    Mutation(
        "alarm: no one-sample drop after a crossing",
        FILES["alarms"],
        "if not on and not crossed and armed and s < level:",
        "if not on and armed and s < level:",
        ALARM_TESTS,
    ),
    Mutation(
        "alarm: release without the hysteresis",
        FILES["alarms"],
        "elif armed and held >= hold_n and s >= level + release:",
        "elif armed and held >= hold_n and s >= level:",
        ALARM_TESTS,
    ),
    Mutation(
        "alarm: held one sample longer",
        FILES["alarms"],
        "elif armed and held >= hold_n and s >= level + release:",
        "elif armed and held > hold_n and s >= level + release:",
        ALARM_TESTS,
    ),
    Mutation(
        "alarm: armed at any dp",
        FILES["alarms"],
        "armed = abs(m) >= arm",
        "armed = abs(m) >= 0.0",
        ALARM_TESTS,
    ),
    Mutation(
        "alarm: noise term of the other side",
        FILES["alarms"],
        "sigma = sigma_pos if m >= 0.0 else sigma_neg",
        "sigma = sigma_neg if m >= 0.0 else sigma_pos",
        ALARM_TESTS,
    ),
    Mutation(
        "scoring: crossing time at the sample past zero, not interpolated",
        FILES["scoring"],
        "last_zero = t[i - 1] + (t[i] - t[i - 1]) * a / (a - b) if a != b else t[i]",
        "last_zero = t[i]",
        ALARM_TESTS,
    ),
    Mutation(
        "scoring: a crossing without leaving the hysteresis band",
        FILES["scoring"],
        "if dp[i] > hysteresis_pa:",
        "if dp[i] > 0.0:",
        ALARM_TESTS,
    ),
    Mutation(
        "scoring: first of a lowering after 0.3 s, not 0.5 s",
        FILES["scoring"],
        "FIRST_CROSSING_GAP_S = 0.5",
        "FIRST_CROSSING_GAP_S = 0.3",
        ALARM_TESTS,
    ),
    Mutation(
        "pressure limiter off (compiled kernel)",
        "hydraulics/circuit.py",
        "lam_a = limiter(pa - pl, c)",
        "lam_a = 0.0 * limiter(pa - pl, c)",
        PUMP_TESTS,
    ),
    Mutation(
        "pressure limiter strokes towards the high line (compiled kernel)",
        "hydraulics/circuit.py",
        "d0 = (1.0 - lam) * d0 + (lam_b - lam_a) * (rate_max * h)",
        "d0 = (1.0 - lam) * d0 + (lam_a - lam_b) * (rate_max * h)",
        PUMP_TESTS,
    ),
    Mutation(
        "pressure limiter off (displacement_rate)",
        "hydraulics/pump.py",
        "return (1.0 - lam) * control + (lam_b - lam_a) * rate_max",
        "return control",
        PUMP_TESTS,
    ),
    Mutation(
        "case drain off (compiled kernel)",
        "hydraulics/circuit.py",
        "        case_a = c[_KCASE] * pa * ra",
        "        case_a = 0.0 * c[_KCASE] * pa * ra",
        CIRCUIT_TESTS + PUMP_TESTS,
    ),
    Mutation(
        "case drain off (flows)",
        "hydraulics/circuit.py",
        "case_drain_a=p.pump.case_drain_m3_s_pa * p_a * r_a,",
        "case_drain_a=0.0 * p.pump.case_drain_m3_s_pa * p_a * r_a,",
        CIRCUIT_TESTS + PUMP_TESTS,
    ),
    Mutation(
        "case drain's end-state Newton dropped",
        "hydraulics/circuit.py",
        "target1 = c[_ONE_AIR] * drain_h / held",
        "target1 = 0.0 * drain_h / held",
        ("tests/test_batch.py::test_step_conserves_oil",),
    ),
    Mutation(
        "end cushion: v = sqrt(a d), the 2 dropped",
        FILES["control"],
        "up = per_v * math.sqrt(2.0 * cushion * max(x_hi - x_m, 0.0))",
        "up = per_v * math.sqrt(cushion * max(x_hi - x_m, 0.0))",
        CONTROL_TESTS,
    ),
    Mutation(
        "end cushion: not applied again after the shaper",
        FILES["control"],
        "        now = min(max(now, -down), up)\n",
        "        now = min(max(now, -vmax), vmax)\n",
        CONTROL_TESTS,
    ),
    Mutation(
        "pitch shaper: its offsets swapped",
        FILES["control"],
        "late, early = int(c[20]), int(c[21])",
        "early, late = int(c[20]), int(c[21])",
        CONTROL_TESTS,
    ),
    Mutation(
        "pitch shaper: the pump lead's next sample not one ahead",
        FILES["control"],
        "            r = r + 1\n",
        "            r = r + 2\n",
        CONTROL_TESTS,
    ),
    Mutation(
        "anti-windup: the rod side's relief not watched",
        FILES["predictive"],
        "x_m >= x_hi or y1 >= p_open or y2 >= p_open:",
        "x_m >= x_hi or y1 >= p_open:",
        ANTI_WINDUP_TESTS,
    ),
    Mutation(
        "anti-windup: the relief's opening at its setting (no corner)",
        FILES["predictive"],
        "RELIEF_CORNERS = 5.0",
        "RELIEF_CORNERS = 0.0",
        ANTI_WINDUP_TESTS,
    ),
    Mutation(
        "step error: a step that misses its tolerance is not sub-stepped",
        FILES["circuit"],
        "| (out[8] > 1.0)",
        "| (out[8] > 1e300)",
        STEP_ERROR_TESTS,
    ),
    Mutation(
        "step error: the residual without the step length",
        FILES["circuit"],
        "r[i] = h * g1[ORDER[i]] - a[i][n_]",
        "r[i] = g1[ORDER[i]] - a[i][n_]",
        STEP_ERROR_TESTS,
    ),
    Mutation(
        "step error: the pilot pistons' travel not held to a tolerance",
        FILES["circuit"],
        "lift = maximum(absolute(r[0]), absolute(r[1])) * c[_INV_TOL_Y]",
        "lift = 0.0 * maximum(absolute(r[0]), absolute(r[1])) * c[_INV_TOL_Y]",
        STEP_ERROR_TESTS,
    ),
    Mutation(
        "step error: the residual not filtered through (I - h J)",
        FILES["circuit"],
        "            r[i] = acc / a[i][i]\n",
        "            r[i] = acc / a[i][i] * 0.0 + r[i]\n",
        STEP_ERROR_TESTS,
    ),
    Mutation(
        "pilot stops not refined",
        "hydraulics/circuit.py",
        "REFINE_SUBSTEPS = 10",
        "REFINE_SUBSTEPS = 1",
        (
            "tests/test_hydraulics.py::test_a_charged_rod_side_across_a_wide_open_pilot",
            "tests/test_pump_limits.py",
        ),
    ),
    Mutation(
        "Coulomb smoothing 5 mm/s",
        "hydraulics/friction.py",
        "        0.0005,",
        "        0.005,",
        PUMP_TESTS,
    ),
    Mutation(
        "flow work without the entrained air",
        "hydraulics/fluid.py",
        "gas = a * ATMOSPHERE_PA * np.log1p(p / ATMOSPHERE_PA)",
        "gas = 0.0 * a * ATMOSPHERE_PA * np.log1p(p / ATMOSPHERE_PA)",
        PUMP_TESTS,
    ),
    Mutation(
        "pump's compression work left out of the energy account",
        FILES["energy"],
        "t_s, shaft - q.pump_b_to_a * (w_a - w_b) + charge_shaft - q.charge_pump * w_l",
        "t_s, 0.0 * shaft",
        PUMP_TESTS,
    ),
    Mutation(
        "pilot pistons' work left out of the energy account",
        FILES["energy"],
        'out["loss_pilot_pistons_j"] = _step_sum(',
        'out["loss_pilot_pistons_j"] = 0.0 * _step_sum(',
        PUMP_TESTS,
    ),
    Mutation(
        "case drain left out of the linear model's K_Li",
        "observer/linear_model.py",
        "        + params.pump.case_drain_m3_s_pa",
        "        + 0.0",
        ("tests/test_linear_model.py",),
    ),
    Mutation(
        "closed-form Jacobian: the valve's contact slope in the check pressure dropped",
        FILES["circuit"],
        "contact_k = -s_contact * spring_y",
        "contact_k = 0.0 * spring_y",
        JACOBIAN_TESTS,
    ),
    Mutation(
        "closed-form Jacobian: the orifice's laminar rounding slope halved",
        FILES["circuit"],
        "(1.0 - 0.5 * d * d / d2)",
        "(1.0 - 0.25 * d * d / d2)",
        JACOBIAN_TESTS,
    ),
    Mutation(
        "closed-form Jacobian: the pilot's free-flow check slope dropped",
        FILES["circuit"],
        "where(dpx < 0.0, c[_G_CHECK]",
        "where(dpx < -1e300, c[_G_CHECK]",
        JACOBIAN_TESTS,
    ),
    Mutation(
        "closed-form Jacobian: the case drain's density slope dropped",
        FILES["circuit"],
        "case_a = c[_KCASE] * (ra + pa * dra)",
        "case_a = c[_KCASE] * ra",
        JACOBIAN_TESTS,
    ),
    Mutation(
        "closed-form Jacobian: the relief's opening rate without its own decay",
        FILES["circuit"],
        "(0.0, ask_a, 0.0, -ask_a, 0.0, 0.0, -inv_tau, 0.0)",
        "(0.0, ask_a, 0.0, -ask_a, 0.0, 0.0, 0.0, 0.0)",
        JACOBIAN_TESTS,
    ),
    Mutation(
        "softplus slope: the logistic of |t| on both sides",
        FILES["circuit"],
        "(1.0 if t > 0.0 else e) / (1.0 + e)",
        "1.0 / (1.0 + e)",
        JACOBIAN_TESTS,
    ),
    Mutation(
        "relief opens 10x faster (compiled kernel)",
        "hydraulics/circuit.py",
        "(ask_a - ua) * c[_R_INV_TAU],",
        "(ask_a - ua) * 10.0 * c[_R_INV_TAU],",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "relief opening time constant halved",
        "hydraulics/valves.py",
        "- opening_pa) / rv.opening_tau_s",
        "- opening_pa) / (0.5 * rv.opening_tau_s)",
        PUMP_TESTS,
    ),
    Mutation(
        "lead: an alarm off before the crossing still counts",
        "observer/scoring.py",
        "& (last_on >= c.t_s - period - 1e-9) ",
        "",
        LEAD_TESTS,
    ),
    Mutation(
        "lead: a drop-out splits the episode",
        "observer/scoring.py",
        "if gap < dropout_s - 1e-12 and not between:",
        "if gap < 0.0 and not between:",
        LEAD_TESTS,
    ),
    Mutation(
        "lead: a drop-out bridged across the crossing the episode ran into",
        "observer/scoring.py",
        "between = np.any((cross > first_on) & (cross < t0))",
        "between = np.any((cross > last_on) & (cross < t0))",
        LEAD_TESTS,
    ),
    Mutation(
        "lead: a 150 ms window on the warning",
        "observer/scoring.py",
        "lo = prev if window_s is None else max(prev, c.t_s - window_s)",
        "lo = max(prev, c.t_s - 0.15)",
        LEAD_TESTS,
    ),
    Mutation(
        "lead: an alarm before a shallow sign change counted false",
        "observer/scoring.py",
        "false = ~used & ~shallow",
        "false = ~used",
        LEAD_TESTS,
    ),
    Mutation(
        "anti-windup: Eq. 23 integrates on the end stop",
        "observer/predictive.py",
        "if x_m <= x_lo or x_m >= x_hi or y1 >= p_open or y2 >= p_open:",
        "if y1 >= p_open or y2 >= p_open:",
        ANTI_WINDUP_TESTS,
    ),
    Mutation(
        "anti-windup: the estimated velocity runs into the top stop",
        "observer/predictive.py",
        "if x_m >= x_hi and n1 > 0.0:",
        "if x_m >= x_hi and n1 > 1e9:",
        ANTI_WINDUP_TESTS,
    ),
    Mutation(
        "anti-windup: integrating past the load range",
        "observer/predictive.py",
        "                integral = held\n",
        "                integral = integral\n",
        ANTI_WINDUP_TESTS,
    ),
    # -- the run inside MuJoCo's control callback, and the designs without scipy.signal
    Mutation(
        "control callback: the sample's lengths never moved on",
        FILES["control_callback"],
        "length[j] = length_now[j]",
        "length[j] = length[j]",
        CALLBACK_TESTS,
    ),
    Mutation(
        "control callback: /tf stamped a step late",
        FILES["control_callback"],
        "tf_t[i] = k * dt",
        "tf_t[i] = (k + 1) * dt",
        CALLBACK_TESTS,
    ),
    Mutation(
        "control callback: the command handed on without its transport delay",
        FILES["control_callback"],
        "j = k - clock[C_N_TRANSPORT]",
        "j = k",
        CALLBACK_TESTS,
    ),
    Mutation(
        "control callback: an end stop of one constraint row not seen",
        FILES["control_callback"],
        "if nefc > 0:",
        "if nefc > 1:",
        CALLBACK_TESTS,
    ),
    Mutation(
        "control callback: the sample's phase a literal (a second specialisation to compile)",
        FILES["control_callback"],
        "np.int64(0),  # phase 0",
        "0,  # phase 0",
        ("tests/test_warm_up.py",),
    ),
    Mutation(
        "run loop: progress only where a check falls on a second",
        FILES["simulation"],
        "stop_marks(n_steps, (check_every, every), ctl_every, external is not None)",
        "stop_marks(n_steps, (check_every,), ctl_every, external is not None)",
        CALLBACK_TESTS,
    ),
    Mutation(
        "run loop: a forward pass too many not refused",
        FILES["simulation"],
        "            if done != nxt:\n",
        "            if False:\n",
        CALLBACK_TESTS,
    ),
    Mutation(
        "zero-order hold over half the sample (Eq. 17)",
        FILES["linear_model"],
        "ms = expm(sample_time_s * np.vstack((em_upper, em_lower)))[:n, :]",
        "ms = expm(0.5 * sample_time_s * np.vstack((em_upper, em_lower)))[:n, :]",
        DESIGN_TESTS,
    ),
    Mutation(
        "kept observer gain not transposed back (duality)",
        FILES["pole_placement"],
        "place_poles(a.T, c.T, poles).gain_matrix.T)",
        "place_poles(a.T, c.T, poles).gain_matrix)",
        DESIGN_TESTS,
    ),
    Mutation(
        "program: MuJoCo's GL turned off over the user's MUJOCO_GL",
        FILES["cli"],
        'os.environ.setdefault("MUJOCO_GL", "disable")',
        'os.environ["MUJOCO_GL"] = "disable"',
        HELP_TESTS,
    ),
    Mutation(
        "a study's default payloads parsed while the parser is built",
        FILES["cli_studies"],
        'default="0,75,150,400,840"',
        'default=_payload_range("0,75,150,400,840")',
        HELP_TESTS,
    ),
)


def _copy(dest: Path) -> None:
    for name in COPIED:
        shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")


def _failures(report: Path) -> list[tuple[str, str]]:
    """(test id, first line of its failure message) of every failed or erroring test."""
    out = []
    for case in ElementTree.parse(report).getroot().iter("testcase"):
        for bad in list(case.findall("failure")) + list(case.findall("error")):
            name = f"{case.get('classname', '')}::{case.get('name', '')}"
            out.append(
                (name, (bad.get("message") or "").splitlines()[0] if bad.get("message") else "")
            )
    return out


def _low_priority() -> None:
    os.nice(10)  # the machine is shared: the mutants wait for everyone else


def run_one(
    m: Mutation | None, with_reference: bool, control_tests: tuple[str, ...] = ()
) -> tuple[str, list[tuple[str, str]], float]:
    """('caught' | 'escaped' | 'broken', (test, first line of its message) of each failure,
    seconds). Caught means an assertion failed; a mutation that only makes code raise
    (NameError, import, typing) is 'broken', not caught. ``m`` None runs the unmutated copy
    (the control) on ``control_tests``."""
    with tempfile.TemporaryDirectory(prefix="mutation-") as tmp:
        dest = Path(tmp) / "project"
        dest.mkdir()
        _copy(dest)
        tests = list(control_tests)
        if m is not None:
            target = dest / m.path
            text = target.read_text()
            count = text.count(m.old)
            if count != 1:
                raise SystemExit(f"mutation {m.name!r}: {m.old!r} occurs {count} times in {m.path}")
            target.write_text(text.replace(m.old, m.new))
            tests = list(m.tests)
        tests += ["tests/test_reference_runs.py"] if with_reference else []
        report = dest / "report.xml"
        env = dict(
            os.environ,
            PYTHONPATH=str(dest),
            PYTHONDONTWRITEBYTECODE="1",
            # a fresh compile per mutant: no cache of the unmutated code is ever read
            NUMBA_CACHE_DIR=str(Path(tmp) / "numba-cache"),
        )
        t0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider"]
            + [f"--junitxml={report}", *tests],
            cwd=dest,
            env=env,
            capture_output=True,
            text=True,
            preexec_fn=_low_priority,
        )
        seconds = time.perf_counter() - t0
        if out.returncode not in (0, 1):
            raise SystemExit(f"pytest exited {out.returncode}\n{out.stdout[-2000:]}")
        failures = _failures(report)
    if not failures:
        return "escaped", [], seconds
    asserted = [n for n, msg in failures if msg.startswith(("assert", "AssertionError"))]
    return ("caught" if asserted else "broken"), failures, seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="run the mutations whose name contains these")
    ap.add_argument("--with-reference-runs", action="store_true")
    args = ap.parse_args()
    todo = [
        m for m in MUTATIONS if not args.only or any(s.lower() in m.name.lower() for s in args.only)
    ]
    control_tests = tuple(dict.fromkeys(t for m in todo for t in m.tests))
    verdict, failed, seconds = run_one(None, args.with_reference_runs, control_tests)
    if verdict != "escaped":
        raise SystemExit(f"the unmutated copy fails its tests ({failed}): nothing to measure")
    print(f"control: the unmutated copy passes ({seconds:.0f} s)")
    rows = []
    for i, m in enumerate(todo, 1):
        print(f"[{i}/{len(todo)}] {m.name} ...", end="", flush=True)
        verdict, failed, seconds = run_one(m, args.with_reference_runs)
        print(f" {verdict} ({seconds:.0f} s)")
        rows.append((m.name, verdict, failed))
    print("\n| mutation | verdict | caught by | its message (measured against the limit) |")
    print("| --- | --- | --- | --- |")
    for name, verdict, failed in rows:
        tests = ", ".join(n for n, _ in failed) or "-"
        msg = failed[0][1].replace("|", "\\|")[:160] if failed else "-"
        print(f"| {name} | {verdict} | {tests} | {msg} |")
    caught = sum(v == "caught" for _, v, _ in rows)
    print(f"\n{caught} of {len(rows)} caught by an assertion")
    sys.exit(0 if caught == len(rows) else 1)


if __name__ == "__main__":
    main()
