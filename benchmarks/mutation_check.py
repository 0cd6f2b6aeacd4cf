"""Would the tests notice a wrong coefficient? One-line mutations of the physics, each run
against the unit and property tests in a temporary copy of the project.

    python benchmarks/mutation_check.py [--only NAME ...] [--with-reference-runs]

Each mutation replaces one exact piece of one line (it must occur exactly once) in a copy of
``hydraulics/``, ``observer/``, ``skidsteer/``, ``models/`` and ``tests/``, then runs the
listed test files there (``pytest -x``, the copy first on ``PYTHONPATH``), after a control
run of the unmutated copy. A mutation is *caught* when an assertion fails, *broken* when the
code only raises (an error, not physics, stopped it), *escaped* when all pass. The reference runs
(``tests/test_reference_runs.py``) are left out unless asked for: the point is that a unit or
property test catches each one, not only the system-level regression. Runs on demand (a few
minutes: numba compiles the circuit afresh in each copy), never inside pytest.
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

CIRCUIT_TESTS = (
    "tests/test_independent_values.py",
    "tests/test_circuit_physics.py",
    # the compiled kernel repeats the components' equations: these hold the two equal
    "tests/test_batch.py::test_kernel_right_hand_side_is_derivatives",
    "tests/test_batch.py::test_force_kernel_is_cylinder_force",
)
OBSERVER_TESTS = ("tests/test_independent_values.py", "tests/test_observer.py")
LEAD_TESTS = ("tests/test_lead.py",)
ANTI_WINDUP_TESTS = ("tests/test_operators.py",)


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
        "hydraulics/cylinder.py",
        "return 1.0 - (self.rod_m / self.bore_m) ** 2",
        "return 1.2 * (1.0 - (self.rod_m / self.bore_m) ** 2)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pilot ratio 3.5 -> 4.2",
        "hydraulics/valves.py",
        '3.5, "-", "DESIGN section 4: pilot ratio',
        '4.2, "-", "DESIGN section 4: pilot ratio',
        CIRCUIT_TESTS,
    ),
    Mutation(
        "cracking pressure counted twice",
        "hydraulics/valves.py",
        "- p_line_pa - cv.cracking_pa) / cv.spring_span_pa",
        "- p_line_pa - 2.0 * cv.cracking_pa) / cv.spring_span_pa",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "cracking pressure counted twice (compiled kernel)",
        "hydraulics/circuit.py",
        "y_chk = (pl - p - c[_CRACK]) * c[_INV_SPAN]",
        "y_chk = (pl - p - 2.0 * c[_CRACK]) * c[_INV_SPAN]",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pilot ratio x 1.2 (compiled kernel)",
        "hydraulics/circuit.py",
        "dpx = q - (pl + (contact + stops) * c[_INV_PILOT])",
        "dpx = q - (pl + (contact + stops) * 1.2 * c[_INV_PILOT])",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "seal friction smoothed over the Stribeck velocity (compiled kernel)",
        "hydraulics/circuit.py",
        "stribeck * tanh(v / c[_V_C]) + c[_C_V] * v",
        "stribeck * tanh(v / c[_V_ST]) + c[_C_V] * v",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "relief conductance x 2",
        "hydraulics/valves.py",
        "return rv.conductance_m3_s_pa * smooth_positive(over, rv.smoothing_pa)",
        "return 2.0 * rv.conductance_m3_s_pa * smooth_positive(over, rv.smoothing_pa)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pilot damping orifice 0.8 -> 1.2 mm",
        "hydraulics/valves.py",
        "        0.8e-3,\n",
        "        1.2e-3,\n",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "accumulator precharge 14 -> 8 bar",
        "hydraulics/charge.py",
        '        14e5, "Pa (gauge)"',
        '        8e5, "Pa (gauge)"',
        CIRCUIT_TESTS,
    ),
    Mutation(
        "cylinder force without alpha (Eq. 3, compiled kernel)",
        "hydraulics/circuit.py",
        "return c[_AP] * (pa - c[_ALPHA] * pb) - (",
        "return c[_AP] * (pa - pb) - (",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "pump delivers 0.9 n V (Eq. 9, compiled kernel)",
        "hydraulics/circuit.py",
        "q_pump = c[_N] * V * where(V >= 0.0, rb, ra)",
        "q_pump = 0.9 * c[_N] * V * where(V >= 0.0, rb, ra)",
        CIRCUIT_TESTS + ("tests/test_batch.py",),
    ),
    Mutation(
        "pump draws from its outlet (upstream density swapped, flows())",
        "hydraulics/circuit.py",
        "disp * np.where(disp >= 0.0, r_b, r_a)",
        "disp * np.where(disp >= 0.0, r_a, r_b)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "entrained air x 2 (compiled kernel)",
        "hydraulics/circuit.py",
        "gas = c[_AIR_ATM] / p_abs\n        vol = e + gas",
        "gas = 2.0 * c[_AIR_ATM] / p_abs\n        vol = e + gas",
        ("tests/test_batch.py",),
    ),
    Mutation(
        "entrained air x 2 (fluid.py)",
        "hydraulics/fluid.py",
        "gas = a * ATMOSPHERE_PA / (p + ATMOSPHERE_PA)",
        "gas = 2.0 * a * ATMOSPHERE_PA / (p + ATMOSPHERE_PA)",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "charge pump back to 8 cm^3/rev",
        "hydraulics/charge.py",
        "        12.6e-6,\n",
        "        8e-6,\n",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "seal friction: viscous term with the wrong sign",
        "hydraulics/friction.py",
        "np.tanh(v / fr.coulomb_velocity_mps) + fr.viscous_n_s_m * v",
        "np.tanh(v / fr.coulomb_velocity_mps) - fr.viscous_n_s_m * v",
        CIRCUIT_TESTS,
    ),
    Mutation(
        "energy: check-valve loss x 1.2",
        "skidsteer/run/energy.py",
        "t_s, q.pocv_l_to_a * (p_l - p_a) + q.pocv_l_to_b * (p_l - p_b)",
        "t_s, 1.2 * (q.pocv_l_to_a * (p_l - p_a) + q.pocv_l_to_b * (p_l - p_b))",
        ("tests/test_independent_values.py",),
    ),
    Mutation(
        "Eq. 13 erratum undone: F[2, 0] = n",
        "observer/linear_model.py",
        "[n / c_a, -a_p / c_a, -k_li / c_a, k_li / c_a],",
        "[n, -a_p / c_a, -k_li / c_a, k_li / c_a],",
        ("tests/test_linear_model.py",),
    ),
    Mutation(
        "observer gain L x 1.2 (Eq. 19)",
        "observer/predictive.py",
        "L = s_x @ l_s @ np.linalg.inv(s_y)",
        "L = 1.2 * (s_x @ l_s @ np.linalg.inv(s_y))",
        OBSERVER_TESTS,
    ),
    Mutation(
        "Eq. 20 predictor one power short",
        "observer/predictive.py",
        "blocks = [powers[n - 1]]",
        "blocks = [powers[n - 2]]",
        OBSERVER_TESTS,
    ),
    Mutation(
        "Eq. 22 load weighting without alpha",
        "observer/predictive.py",
        "-hydraulics.cylinder.area_ratio * a_p,",
        "-a_p,",
        OBSERVER_TESTS,
    ),
    Mutation(
        "Eq. 23 half-sample correction with the wrong sign",
        "observer/predictive.py",
        "ki * (T * integral - 0.5 * T * f_err)",
        "ki * (T * integral + 0.5 * T * f_err)",
        OBSERVER_TESTS,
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
        "if x_m <= x_lo or x_m >= x_hi:  # on an end stop",
        "if False:  # on an end stop",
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


def run_one(m: Mutation | None, with_reference: bool) -> tuple[str, list[str], float]:
    """('caught' | 'escaped' | 'broken', the tests that caught it, seconds). Caught means an
    assertion failed; a mutation that only makes code raise (NameError, import, typing) is
    'broken', not caught. ``m`` None runs the unmutated copy (the control)."""
    with tempfile.TemporaryDirectory(prefix="mutation-") as tmp:
        dest = Path(tmp)
        _copy(dest)
        tests = list(CIRCUIT_TESTS + OBSERVER_TESTS)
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
        env = dict(os.environ, PYTHONPATH=str(dest), PYTHONDONTWRITEBYTECODE="1")
        t0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider"]
            + [f"--junitxml={report}", *tests],
            cwd=dest,
            env=env,
            capture_output=True,
            text=True,
        )
        seconds = time.perf_counter() - t0
        if out.returncode not in (0, 1):
            raise SystemExit(f"pytest exited {out.returncode}\n{out.stdout[-2000:]}")
        failures = _failures(report)
    if not failures:
        return "escaped", [], seconds
    asserted = [n for n, msg in failures if msg.startswith(("assert", "AssertionError"))]
    return ("caught" if asserted else "broken"), [n for n, _ in failures], seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="run the mutations whose name contains these")
    ap.add_argument("--with-reference-runs", action="store_true")
    args = ap.parse_args()
    todo = [
        m for m in MUTATIONS if not args.only or any(s.lower() in m.name.lower() for s in args.only)
    ]
    verdict, failed, seconds = run_one(None, args.with_reference_runs)
    if verdict != "escaped":
        raise SystemExit(f"the unmutated copy fails its tests ({failed}): nothing to measure")
    print(f"control: the unmutated copy passes ({seconds:.0f} s)")
    rows = []
    for i, m in enumerate(todo, 1):
        print(f"[{i}/{len(todo)}] {m.name} ...", end="", flush=True)
        verdict, failed, seconds = run_one(m, args.with_reference_runs)
        print(f" {verdict} ({seconds:.0f} s)")
        rows.append((m.name, verdict, failed))
    print("\n| mutation | verdict | caught by |\n| --- | --- | --- |")
    for name, verdict, failed in rows:
        print(f"| {name} | {verdict} | {', '.join(failed) or '-'} |")
    caught = sum(v == "caught" for _, v, _ in rows)
    print(f"\n{caught} of {len(rows)} caught by an assertion")
    sys.exit(0 if caught == len(rows) else 1)


if __name__ == "__main__":
    main()
