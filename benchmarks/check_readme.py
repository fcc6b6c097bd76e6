"""Every number in the README's result tables must come from a committed results file.

Usage::

    python -m benchmarks.check_readme        # exit 1 and list the numbers without a source

It reads the tables (lines starting with ``|``) of the README section ``## Results so far``,
takes every number in their body rows (``0.058``, ``40 000``, ``35 / 50``, ``[0.56, 0.81]``),
and looks for it, rounded to as many decimals as the README shows, among all numbers in
``benchmarks/results/`` (CSV, Markdown and JSON files). A number that appears nowhere there is
reported: it was typed, not measured. The test suite runs this on the real README.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Iterable

ROOT = Path(__file__).resolve().parent.parent
SECTION = "## Results so far"

# A number as the README writes it: optional sign, digits with thin/normal spaces as thousands
# separators ("40 000"), an optional decimal part.
_README_NUMBER = re.compile(r"(?<![\w.])[-−]?\d{1,3}(?:[ \u2009\u202f]\d{3})+(?:\.\d+)?(?![\w.])|(?<![\w.])[-−]?\d+(?:\.\d+)?(?![\w.])")
_DATA_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def results_section(readme: str) -> str:
    """The text of the README's results section (up to the next ``## `` heading)."""
    start = readme.find(SECTION)
    if start < 0:
        return ""
    end = readme.find("\n## ", start + len(SECTION))
    return readme[start: end if end >= 0 else len(readme)]


def table_numbers(section: str) -> list[str]:
    """Numbers in the body rows of the section's Markdown tables (header and rule rows skipped)."""
    out: list[str] = []
    lines = section.splitlines()
    for i, line in enumerate(lines):
        if not line.startswith("|") or set(line) <= set("|-: "):
            continue
        is_header = i + 1 < len(lines) and set(lines[i + 1]) <= set("|-: ") and lines[i + 1].startswith("|")
        if is_header:
            continue
        for cell in line.strip("|").split("|")[1:]:  # the first cell names the row
            out += [m.group(0) for m in _README_NUMBER.finditer(cell)]
    return out


def _normalise(token: str) -> tuple[float, int]:
    """``(value, decimals)`` of a README number."""
    t = re.sub(r"[ \u2009\u202f]", "", token).replace("−", "-")
    decimals = len(t.split(".", 1)[1]) if "." in t else 0
    return float(t), decimals


def known_values(files: Iterable[Path]) -> set[str]:
    """Every number found in ``files``, rounded to 0–4 decimals, as strings."""
    seen: set[str] = set()
    for path in files:
        for m in _DATA_NUMBER.finditer(path.read_text(errors="replace")):
            v = float(m.group(0))
            for d in range(5):
                seen.add(f"{round(v, d):.{d}f}")
    return seen


def missing_numbers(readme: str, results: Path) -> list[str]:
    """README table numbers without a source among the numbers of ``results``."""
    files = [p for p in results.rglob("*") if p.suffix in (".csv", ".md", ".json") and p.is_file()]
    known = known_values(files)
    out = []
    for token in table_numbers(results_section(readme)):
        value, decimals = _normalise(token)
        if f"{value:.{decimals}f}" not in known:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--readme", default=str(ROOT / "README.md"), help="README to check")
    p.add_argument("--results", default=str(ROOT / "benchmarks" / "results"), help="results folder")
    args = p.parse_args(argv)
    missing = missing_numbers(Path(args.readme).read_text(), Path(args.results))
    if missing:
        print(f"check_readme: {len(missing)} number(s) in the results tables have no row in {args.results}: "
              + ", ".join(missing))
        return 1
    print("check_readme: every number in the results tables has a source row")
    return 0


if __name__ == "__main__":
    sys.exit(main())
