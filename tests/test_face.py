"""The package face: ``import skidsteer`` names the public API. A change to these names is a
change for every user; make it here deliberately, with a note."""

import subprocess
import sys

import skidsteer

FACE = [
    "CompiledController",
    "Controller",
    "Machine",
    "OperatingPoint",
    "PAYLOAD_MAX_KG",
    "Recording",
    "Run",
    "RunParams",
    "Scenario",
    "__version__",
    "load_model",
    "load_scenario",
    "read_recording",
    "save_run",
    "scenario_names",
    "score_arrays",
    "simulate",
    "simulate_batch",
    "sweep",
]


def test_the_face_names_the_public_api():
    assert skidsteer.__all__ == FACE


def test_every_name_resolves_with_a_docstring():
    for name in FACE:
        value = getattr(skidsteer, name)
        if callable(value):
            assert (value.__doc__ or "").strip(), f"skidsteer.{name} has no docstring"


def test_the_face_is_the_module_object_itself():
    from skidsteer.records.recording import read_recording
    from skidsteer.run import scenarios
    from skidsteer.run.simulation import simulate

    assert skidsteer.simulate is simulate and skidsteer.read_recording is read_recording
    assert skidsteer.load_scenario is scenarios.resolve
    assert skidsteer.scenario_names() == scenarios.names()


def test_an_unknown_name_is_an_attribute_error():
    try:
        skidsteer.simulat  # noqa: B018
    except AttributeError as exc:
        assert "simulat" in str(exc)
    else:
        raise AssertionError("a misspelt name resolved")


def test_importing_the_face_loads_nothing_heavy():
    """``import skidsteer`` (what the command line's start pays) loads neither MuJoCo nor
    numba nor the run loop."""
    code = (
        "import sys, skidsteer\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('mujoco', 'numba', 'scipy') or m.startswith('skidsteer.')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
