"""Write the table of declared parameters into docs/limits.md (between its two markers).

Run from the repository root: ``python docs/make_limits.py``.  The test suite checks that the page
holds what :func:`worlds.validation.limits_table` gives, so the page and the code cannot disagree.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from worlds.validation import limits_table

BEGIN, END = "<!-- declared parameters: begin -->", "<!-- declared parameters: end -->"
PAGE = Path(__file__).resolve().parent / "limits.md"

if __name__ == "__main__":
    for name in ("worlds", "options", "skills", "skillworks"):  # every declaration registers when its module loads
        for info in pkgutil.walk_packages(importlib.import_module(name).__path__, f"{name}."):
            if not info.name.endswith("__main__"):
                importlib.import_module(info.name)
    page = PAGE.read_text(encoding="utf-8")
    head, rest = page.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    PAGE.write_text(f"{head}{BEGIN}\n\n{limits_table()}\n{END}{tail}", encoding="utf-8")
    print(f"wrote {PAGE}")
