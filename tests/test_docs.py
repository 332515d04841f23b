"""The documentation site: it builds under ``mkdocs build --strict``, its nav lists exactly the
pages under ``docs/``, and the API pages cover every public module.

The code blocks of the pages are run by the root ``conftest.py`` (Sybil), not here.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml", reason="PyYAML (a dependency of mkdocs) is not installed")

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGES = ("options", "skills", "worlds", "skillworks")


def nav_pages(node) -> list[str]:
    """Every page path named in a mkdocs ``nav`` (nested lists of ``{title: path | list}``)."""
    if isinstance(node, str):
        return [node]
    if isinstance(node, list):
        return [p for item in node for p in nav_pages(item)]
    if isinstance(node, dict):
        return [p for value in node.values() for p in nav_pages(value)]
    raise TypeError(f"unexpected nav entry {node!r}")


def config() -> dict:
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))


def public_modules(package: str) -> set[str]:
    """Dotted names of the package's modules and subpackages, leaving out any ``_x`` part."""
    names = set()
    for path in (ROOT / package).rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(part.startswith("_") for part in parts):
            continue
        names.add(".".join(parts))
    return names


def test_nav_lists_exactly_the_pages_under_docs():
    nav = nav_pages(config()["nav"])
    assert len(nav) == len(set(nav)), f"pages listed twice in the nav: {sorted(p for p in nav if nav.count(p) > 1)}"
    missing = sorted(p for p in nav if not (DOCS / p).is_file())
    assert not missing, f"nav pages with no file under docs/: {missing}"
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert on_disk == set(nav), f"docs/ pages missing from the nav of mkdocs.yml: {sorted(on_disk - set(nav))}"


def test_api_pages_cover_every_public_module():
    for package in PACKAGES:
        page = (DOCS / "api" / f"{package}.md").read_text(encoding="utf-8")
        documented = set(re.findall(r"^::: ([\w.]+)", page, flags=re.M))
        missing = sorted(public_modules(package) - documented)
        assert not missing, f"add '::: <module>' lines for {missing} to docs/api/{package}.md"
        unknown = sorted(documented - public_modules(package))
        assert not unknown, f"docs/api/{package}.md documents modules that are not public ones: {unknown}"


def test_no_link_leaves_the_docs_folder():
    """mkdocs cannot serve a file outside docs/: source files are named by their path in text."""
    for page in DOCS.rglob("*.md"):
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text(encoding="utf-8")):
            if "://" in target or target.startswith("#"):
                continue
            resolved = (page.parent / target.split("#")[0]).resolve()
            assert resolved.is_relative_to(DOCS.resolve()), f"{page.relative_to(ROOT)} links out of docs/: {target}"
            assert resolved.exists(), f"{page.relative_to(ROOT)} links to a missing file: {target}"


def test_site_builds_strictly(tmp_path):
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip("mkdocs is not installed (pip install -e '.[docs]')")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stdout[-4000:]}\n{done.stderr[-4000:]}"
    assert (tmp_path / "site" / "index.html").is_file()
    assert (tmp_path / "site" / "api" / "options" / "index.html").is_file()
