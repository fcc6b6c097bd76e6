"""Helper (not a test module): the tiny "wall" checkpoint builder, re-exported from conftest.

(A conftest.py here would shadow tests/conftest.py's helpers, which other folders import
as ``from conftest import ...``.)
"""

from conftest import TINY_MODEL as SMALL  # noqa: F401
from conftest import build_wall_checkpoint  # noqa: F401
