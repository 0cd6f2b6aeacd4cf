"""`skidsteer paper`: the report at reduced resolution has both numbers in every row."""

from __future__ import annotations

import math
import re

import pytest

from skidsteer import cli
from skidsteer.run.params import RunParams
from skidsteer.studies import paper

# Targets set on the welded frame that the free machine on its tyres no longer meets
# (measured figures in docs/pump-mode-oscillation.md and the commit message).
ON_TYRES = pytest.mark.xfail(
    strict=True,
    reason="target set on the welded frame; on the tyre truth it moved (the tyres' commit)",
)

RESULTS = ("Eq. 1", "Fig. 3", "Table 1", "Fig. 5", "Eq. 24-25", "Fig. 6", "controller", "map")


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[paper.Report, object]:
    out = tmp_path_factory.mktemp("paper")
    assert cli.main(["paper", "--quick", "--out", str(out)]) == 0
    # the same computation, kept as objects (the command returns only its files)
    return paper.build_report(out, paper.REDUCED), out


def test_every_result_of_the_paper_has_rows(built) -> None:
    report, _ = built
    titles = " ".join(s.title for s in report.sections)
    for name in RESULTS:
        assert name in titles, name
    for s in report.sections:
        assert s.rows, s.title


def test_every_row_has_both_numbers_a_command_and_a_parameter_hash(built) -> None:
    report, _ = built
    number = re.compile(r"\d")
    for r in report.rows:
        assert r.paper.strip() and r.project.strip(), r.quantity
        assert number.search(r.project), f"{r.quantity}: no number in {r.project!r}"
        assert math.isfinite(r.value), f"{r.quantity}: project value {r.value!r}"
        assert r.why.strip() and r.difference.strip(), r.quantity
        assert r.command.startswith("skidsteer "), r.quantity
        assert re.fullmatch(r"[0-9a-f]{12}( / [0-9a-f]{12})*", r.params_hash), r.quantity
    assert report.params_hash == paper.params_hash(RunParams())
    for name in ("mujoco", "numpy", "matplotlib"):
        assert name in report.versions


def test_physics_rows_are_the_physics(built) -> None:
    """A few rows checked against what they must be: the Eq. 1 speeds within leakage of the
    ideal, the oscillation present without control and gone with it, Table 1 reproduced."""
    report, _ = built
    rows = {r.quantity: r for r in report.rows}
    ratio = rows["speed per displacement, III / IV [-]"].value
    alpha = RunParams().hydraulics.cylinder.area_ratio
    assert ratio == pytest.approx(1.0 / alpha, rel=0.1)
    assert rows["limit cycle"].value >= 4
    assert rows["III<->IV switches, 0 kg"].value < 4
    assert rows["pressure resonance: frequency [Hz], damping [-]"].value == pytest.approx(
        6.5, abs=0.1
    )
    truth = next(r for q, r in rows.items() if q.startswith("pressure resonance of the truth,"))
    truth = truth.value
    assert 3.0 < truth < 6.5  # the truth rings below the closed-line model


def test_files_written_offline_and_deterministic(built) -> None:
    report, out = built
    md = (out / "report.md").read_text(encoding="utf-8")
    page = (out / "report.html").read_text(encoding="utf-8")
    assert md == paper.render_markdown(report)  # the command and the library agree: same bytes
    for s in report.sections:
        for name, _ in s.figures:
            assert f"]({name})" in md
    assert page.count('src="data:image/png;base64,') == sum(len(s.figures) for s in report.sections)
    assert not re.search(r"""src="(?!data:)""", page)  # nothing fetched from elsewhere
    assert not re.search(r"wall[- ]?(clock|time|_s)", md.lower())


def test_bad_out_is_one_line_exit_2(tmp_path, capsys) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert cli.main(["paper", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a directory" in err[0]
    assert cli.main(["paper", "--out", str(tmp_path / "missing" / "dir")]) == 2
