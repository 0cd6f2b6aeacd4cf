"""The compiled actuator callback (hydraulics.native) against the Python one."""

import math
import random

import mujoco
import numpy as np
import pytest

from hydraulics import native
from hydraulics.circuit import (
    N_STATES,
    HydraulicParams,
    cylinder_force_kernel,
    step_constants,
    step_kernel,
)
from skidsteer.machine.plant import Plant
from skidsteer.run.simulation import simulate


def test_compiled_kernels_equal_the_python_floats():
    """numba compiles the same source; over random states the bits agree."""
    c = step_constants(HydraulicParams())
    ca = np.array(c)
    rng = random.Random(3)
    for _ in range(2000):
        s = (
            rng.uniform(-3e-5, 3e-5),
            rng.uniform(-0.9e5, 250e5),
            rng.uniform(-0.9e5, 250e5),
            rng.uniform(0.0, 30e5),
            rng.uniform(-0.1, 1.1),
            rng.uniform(-0.1, 1.1),
            rng.uniform(0.0, 30e5),
            rng.uniform(0.0, 30e5),
        )
        args = (*s, rng.uniform(-3e-5, 3e-5), rng.uniform(-0.1, 0.7), rng.uniform(-1, 1), 1e-3)
        assert native.step_kernel_native(*args, ca) == step_kernel(*args, c)
        f = (s[1], s[2], args[10])
        assert native.cylinder_force_kernel_native(*f, ca) == cylinder_force_kernel(*f, c)


@pytest.mark.parametrize(
    "scenario,payload,controller,overrides",
    [
        ("lower-fast", 0.0, "baseline", {}),
        ("lower-fast", 100.0, "predictive", {}),
        ("raise-lower", 400.0, "baseline", {"control.transport_delay_s": 0.012}),
    ],
)
def test_native_and_python_runs_are_bit_identical(scenario, payload, controller, overrides):
    runs = [
        simulate(
            scenario,
            payload_kg=payload,
            controller=controller,
            overrides={**overrides, "simulation.native": flag},
        )
        for flag in (0.0, 1.0)
    ]
    py, nat = runs
    assert py.quadrant_switches() == nat.quadrant_switches()
    for group in ("boom", "observer"):
        for key, value in getattr(py, group).items():
            np.testing.assert_array_equal(getattr(nat, group)[key], value, err_msg=key)
    np.testing.assert_array_equal(nat.tf_pos, py.tf_pos)


def test_callback_log_holds_each_step():
    """Row k: the state entering step k, and MuJoCo's values during step k."""
    plant = Plant(200.0, native=True)
    d = plant.data
    sid = plant.actuator.state_actuator_id
    with plant:
        log = plant.actuator.start_log(40, [(d.qpos, 0), (d.actuator_velocity, sid)])
        states, qpos = [], []
        for _ in range(30):
            states.append(plant.state.copy())
            qpos.append(float(d.qpos[0]))
            plant.step(-1e-5)
        assert plant.actuator.stop_log() == 30
        mujoco.mj_step(plant.model, d)  # not logged any more
    np.testing.assert_array_equal(log[:30, :N_STATES], np.array(states))
    np.testing.assert_array_equal(log[:30, N_STATES], qpos)
    assert not log[30:].any()
    assert np.all(log[5:30, N_STATES + 1] < 0.0)  # lowering


def test_backends_do_not_mix():
    """MuJoCo's callbacks are process-global: one backend at a time, with a clear error."""
    a, b = Plant(0.0, native=True), Plant(0.0, native=False)
    with a:
        with pytest.raises(RuntimeError, match="native hydraulic actuator is installed"):
            b.install()
    with b:  # after the native one left, the Python one runs
        b.step(0.0)
        assert math.isfinite(b.actuator.force_n)


def test_no_compile_beside_python_callbacks():
    """MuJoCo's compiler calls the act callbacks and fails inside Python ones: a clear error
    instead of MuJoCo's "Python exception raised"; the compiled callbacks do not stop it."""
    python = Plant(0.0, native=False)
    with python:
        with pytest.raises(RuntimeError, match="while a hydraulic actuator with Python"):
            Plant(100.0)
    compiled = Plant(0.0, native=True)
    with compiled:
        assert Plant(100.0).model.nu == compiled.model.nu


def test_bad_probe_rejected():
    plant = Plant(0.0, native=True)
    with pytest.raises(ValueError, match="probe index 99"):
        plant.actuator.start_log(3, [(plant.data.qpos, 99)])
    with pytest.raises(ValueError, match=r"shape \(3, 9\), got float64\(3, 6\)"):
        plant.actuator.start_log(3, [(plant.data.qpos, 0)], out=np.zeros((3, 6)))


def test_a_collected_actuator_leaves_a_newer_one_alone():
    """Uninstalled, then replaced on the same MjData: collecting the old actuator must not
    remove the new one's slot (the callbacks would silently stop)."""
    import gc

    from hydraulics.actuator import HydraulicActuator
    from skidsteer.machine.multibody import LIFT_TENDONS

    plant = Plant(0.0, native=True)
    m, d = plant.model, plant.data
    args = (m, d, plant.params, LIFT_TENDONS, plant.machine.retracted_length_m)
    old = HydraulicActuator(*args, native=True)
    old.install()
    old.uninstall()
    new = HydraulicActuator(*args, native=True)
    new.set_state(plant.state.copy())
    new.install()
    try:
        del old
        gc.collect()
        assert native.registered(d)
        mujoco.mj_step(m, d, nstep=20)
        assert new.force_n > 0.0  # still computed: the boom is held
    finally:
        new.uninstall()
    assert not native.registered(d)


def test_cached_callback_follows_an_edit_of_the_circuit(tmp_path):
    """numba caches the callback by its own code; the hydraulics sources' hash in its closure
    makes an edited circuit.py recompile it instead of running the old physics."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    for name in ("hydraulics", "skidsteer", "observer", "models"):
        shutil.copytree(root / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    check = (
        "import numpy as np\n"
        "from skidsteer.run.simulation import simulate\n"
        "a, b = (simulate('lower-fast', overrides={'simulation.native': f}) for f in (0.0, 1.0))\n"
        "print(np.array_equal(a.boom['p_a_pa'], b.boom['p_a_pa']), float(a.boom['p_a_pa'][-1]))\n"
    )

    def run() -> tuple[str, str]:
        out = subprocess.run(
            [sys.executable, "-c", check],
            cwd=tmp_path,
            env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"},
            capture_output=True,
            text=True,
            check=True,
        )
        return tuple(out.stdout.split())

    same, p_end = run()
    assert same == "True"
    circuit = tmp_path / "hydraulics" / "circuit.py"
    text = circuit.read_text()
    edited = text.replace(
        "q_pump = c[_N] * V * where(V >= 0.0, rb, ra)",
        "q_pump = 1.01 * c[_N] * V * where(V >= 0.0, rb, ra)",
    )
    assert edited != text
    circuit.write_text(edited)
    same_after, p_end_after = run()
    assert same_after == "True"  # the native callback follows the edit
    assert p_end_after != p_end
