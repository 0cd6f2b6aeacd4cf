"""The mutation table (benchmarks/mutation_check.py) stays runnable: every mutation's text
occurs exactly once in its file and names tests that exist, so a change of the code that
moves a mutated line is noticed here, not when the table is next run."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _table():
    spec = importlib.util.spec_from_file_location(
        "mutation_check", ROOT / "benchmarks" / "mutation_check.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["mutation_check"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_every_mutation_finds_its_text_once_and_its_tests():
    mc = _table()
    assert len(mc.MUTATIONS) > 50
    for m in mc.MUTATIONS:
        text = (ROOT / m.path).read_text()
        assert text.count(m.old) == 1, f"{m.name!r}: {m.old!r} occurs {text.count(m.old)} times"
        assert m.old != m.new, m.name
        for test in m.tests:
            assert (ROOT / test.split("::")[0]).is_file(), f"{m.name!r}: no {test}"
