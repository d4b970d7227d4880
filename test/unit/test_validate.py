"""``regen-suspension validate``: the generated "thesis vs here" table and docs/validation.md."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from regen_suspension.cli import main
from regen_suspension.commands.validate import (
    CALIBRATION,
    CHECKS,
    GENERATED_BY,
    KINDS,
    VALIDATION,
    checks_for,
)

ROOT = Path(__file__).resolve().parents[2]
HEADER = "| quantity | thesis | here | tolerance | kind |"


def _table_rows(text: str) -> list[list[str]]:
    """Every data row of every table with the validate header, as cells."""
    rows: list[list[str]] = []
    in_table = False
    for line in text.splitlines():
        if line == HEADER:
            in_table = True
            continue
        if in_table and line.startswith("|---"):
            continue
        if in_table and line.startswith("| "):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])]
            rows.append(cells)
        else:
            in_table = False
    return rows


def test_check_table_is_well_formed() -> None:
    quantities = [c.quantity for c in CHECKS]
    assert len(quantities) == len(set(quantities)), "duplicate quantity"
    assert {c.kind for c in CHECKS} == set(KINDS)
    assert 0 < len(checks_for(quick=True)) < len(checks_for(quick=False)) == len(CHECKS)


def test_kinds_follow_the_config() -> None:
    kind = {c.quantity: c.kind for c in CHECKS}

    def of(fragment: str) -> str:
        (match,) = [k for q, k in kind.items() if fragment in q]
        return match

    # fitted (config/*.yaml): t_sw to the mean eta_e, thermal conductances, pump losses, the design fit
    assert of("prototype: mean η_e over the map") == CALIBRATION
    assert of("winding hot spot") == CALIBRATION
    assert of("prototype: η_t max") == CALIBRATION
    assert of("design: η_t max") == CALIBRATION
    assert of("R_ext of the P_g maximum") == CALIBRATION
    # predicted
    assert of("Eq. 4.8") == VALIDATION
    assert of("η_e minimum") == VALIDATION
    assert of("η_e standard deviation") == VALIDATION
    assert of("prototype: η_e at the η_t max") == VALIDATION
    assert of("η_t best") == VALIDATION
    assert of("class C, four corners") == VALIDATION
    assert of("front quarter car") == VALIDATION


def test_validate_quick_writes_the_table_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, js = tmp_path / "validation.md", tmp_path / "validation.json"
    assert main(["validate", "--quick", "--quiet", "--out", str(out), "--json", str(js)]) == 0
    assert "rows within tolerance" in capsys.readouterr().out
    text = out.read_text(encoding="utf-8")
    assert text.startswith(GENERATED_BY)
    rows = _table_rows(text)
    expected = checks_for(quick=True)
    assert [r[0] for r in rows] == [c.quantity for c in expected]
    assert [r[4] for r in rows] == [c.kind for c in expected]
    assert [r[1] for r in rows] == [c.thesis for c in expected]
    assert all(len(r) == 5 and r[2] for r in rows)
    doc = json.loads(js.read_text(encoding="utf-8"))
    assert doc["mode"] == "quick"
    assert [r["quantity"] for r in doc["rows"]] == [c.quantity for c in expected]
    # the quick subset holds today's fitted and predicted numbers
    by_q = {r["quantity"]: r for r in doc["rows"]}
    assert by_q["short-circuit damping at the piston, 3/2·K_e²/(R·τ²) (Eq. 4.8)"]["within"]
    assert by_q["c_eq → piston damping, ideal (Algorithm 2)"]["within"]
    assert not list(tmp_path.glob(".*.tmp")), "temporary file left behind"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["validate", "--bogus"], "unrecognized arguments"),
        (["validate", "--out"], "expected one argument"),
        (["validate", "--quick", "--out", "/nonexistent-dir/v.md"], "--out: directory"),
        (["validate", "--quick", "--json", "/nonexistent-dir/v.json"], "--json: directory"),
    ],
)
def test_bad_options_are_one_line_exit_2(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    code: int | str | None
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors exit from the parser
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err


def test_out_into_a_directory_is_rejected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "--quick", "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_docs_validation_md_is_the_commands_output() -> None:
    path = ROOT / "docs" / "validation.md"
    text = path.read_text(encoding="utf-8")
    assert text.startswith(GENERATED_BY + " (full)"), (
        "docs/validation.md: rerun `regen-suspension validate --out docs/validation.md`"
    )
    rows = _table_rows(text)
    expected = checks_for(quick=False)
    assert [r[0] for r in rows] == [c.quantity for c in expected], (
        "rows differ: rerun validate --out docs/validation.md"
    )
    assert [(r[1], r[3], r[4]) for r in rows] == [(c.thesis, c.tolerance, c.kind) for c in expected]
