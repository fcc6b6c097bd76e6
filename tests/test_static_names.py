"""Static check: no module of the project uses a name it never defines.

Python finds an undefined name only when the line runs; in a code path that runs at the end of
an hour-long job (a benchmark writing its row) that is an hour lost. pyflakes finds them all in
a second. Unused imports are allowed: several import a package for its side effects (the
Gymnasium registrations).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pyflakes import api as pyflakes_api, messages
from pyflakes.reporter import Reporter

ROOT = Path(__file__).resolve().parent.parent
FATAL = (messages.UndefinedName, messages.UndefinedLocal, messages.UndefinedExport, messages.DuplicateArgument,
         messages.ReturnOutsideFunction, messages.YieldOutsideFunction, messages.ContinueOutsideLoop,
         messages.BreakOutsideLoop)


class _Collect(Reporter):
    def __init__(self) -> None:
        super().__init__(None, None)
        self.found: list[str] = []

    def flake(self, message) -> None:
        if isinstance(message, FATAL):
            self.found.append(str(message))

    def syntaxError(self, filename, msg, lineno, offset, text) -> None:
        self.found.append(f"{filename}:{lineno}: {msg}")

    def unexpectedError(self, filename, msg) -> None:
        self.found.append(f"{filename}: {msg}")


@pytest.mark.parametrize("package", ["tcwm_gym", "agents", "benchmarks", "tests"])
def test_no_undefined_names(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"no Python files under {package}/"
    reporter = _Collect()
    for f in files:
        pyflakes_api.checkPath(str(f), reporter)
    assert reporter.found == [], "\n".join(reporter.found)


def test_the_check_sees_an_undefined_name(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def row(out):\n    done.write_text(out)\n")
    reporter = _Collect()
    pyflakes_api.checkPath(str(bad), reporter)
    assert len(reporter.found) == 1 and "undefined name 'done'" in reporter.found[0]
