"""README number check: table numbers need a source row; the real README passes."""

from __future__ import annotations

from pathlib import Path

from benchmarks.check_readme import ROOT, main, missing_numbers, table_numbers

README = """# x

## Results so far

| task | NMSE | episodes |
|---|---|---|
| wall | 0.058 / 0.069 | 40 000 |
| maze | 0.123 | 35 / 50 |

Prose numbers like 0.999 are not checked.

## Design notes

| a | 7.77 |
|---|---|
| b | 8.88 |
"""


def test_table_numbers_skip_headers_rules_row_names_and_other_sections():
    from benchmarks.check_readme import results_section

    assert table_numbers(results_section(README)) == ["0.058", "0.069", "40 000", "0.123", "35", "50"]


def test_numbers_without_a_source_are_reported(tmp_path):
    res = tmp_path / "results"
    res.mkdir()
    (res / "a.csv").write_text("task,nmse_h1,nmse_h5,frames,succ,eps\nwall,0.05812,0.06877,40000,35,50\n")
    assert missing_numbers(README, res) == ["0.123"]
    (res / "b.json").write_text('{"nmse": 0.1229}')
    assert missing_numbers(README, res) == []


def test_the_readme_passes_its_own_number_check():
    assert main(["--readme", str(ROOT / "README.md"), "--results", str(ROOT / "benchmarks" / "results")]) == 0
    assert Path(ROOT / "README.md").exists()
