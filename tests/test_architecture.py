"""The layout: who imports whom, module sizes, the scripts of examples/, and what the wheel holds.

Rules (docs/architecture.md): ``worlds`` imports none of ours; ``options`` may import
``worlds``; the kernel ``options.core`` imports nothing of ours but itself (and may import
``worlds``); ``skills`` imports only the kernel of options; ``options`` never imports
``skills``; ``skillworks`` (the application) imports all three; nothing imports
``examples`` (short scripts, not installed).  Imports inside functions count too.

Task families have rooms, ``skillworks.tasks.<family>``, which import no other room; no
module of ``options`` or ``skills`` is named after a family, and a module of ``worlds``
named after one is the file of a registered world.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("worlds", "options", "skills", "skillworks")
OURS = set(PACKAGES) | {"examples"}
KERNEL = "options.core"
"""What ``skills`` may import of ``options``, and what imports nothing of ours but itself (and ``worlds``)."""
LINE_LIMIT = 600
ROOMS = "skillworks.tasks"
FAMILIES = sorted(p.name for p in (ROOT / "skillworks" / "tasks").iterdir() if (p / "__init__.py").exists())
"""The task families: the rooms under ``skillworks/tasks/``."""


def _modules() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py") if "__pycache__" not in p.parts)


def _name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(module: str, names: list[str]) -> list[str]:
    """``from module import names``: the submodules named, else the module itself."""
    folder = ROOT.joinpath(*module.split("."))
    subs = [f"{module}.{n}" for n in names if (folder / f"{n}.py").exists() or (folder / n / "__init__.py").exists()]
    return subs if len(subs) == len(names) else subs + [module]


def imports_of(path: Path, source: str | None = None) -> set[str]:
    """Every module of ours that ``path`` (or ``source`` as if it were there) imports, at any depth."""
    here = _name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    source = path.read_text(encoding="utf-8") if source is None else source
    found: set[str] = set()
    for node in ast.walk(ast.parse(source, filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.update(_resolve(module, [alias.name for alias in node.names]))
    return {m for m in found if m.split(".")[0] in OURS}


def violations(path: Path, source: str | None = None) -> list[str]:
    """The imports of ``path`` that break the rules, each with the rule."""
    here = _name(path)
    top = here.split(".")[0]
    in_kernel = here == KERNEL or here.startswith(KERNEL + ".")
    bad = []
    for module in sorted(imports_of(path, source)):
        other = module.split(".")[0]
        if other == "examples":
            bad.append(f"{module} (nothing imports examples)")
        elif in_kernel and other != "worlds" and not (module == KERNEL or module.startswith(KERNEL + ".")):
            bad.append(f"{module} (the kernel imports only itself and worlds)")
        elif here.startswith(ROOMS + ".") and module.startswith(ROOMS + ".") \
                and module.split(".")[2] != here.split(".")[2]:
            bad.append(f"{module} (a task room imports no other room)")
        elif other == top:
            continue
        elif top == "worlds":
            bad.append(f"{module} (worlds imports none of ours)")
        elif top == "options" and other != "worlds":
            bad.append(f"{module} (options imports only worlds)")
        elif top == "skills" and other == "options" and not module.startswith(KERNEL + "."):
            bad.append(f"{module} (skills uses only the kernel, {KERNEL}, of options)")
        elif top == "skills" and other not in ("options", "worlds"):
            bad.append(f"{module} (skills imports options and worlds only)")
    return bad


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_follow_the_rules(path):
    assert violations(path) == []


def test_the_rules_see_every_kind_of_import():
    assert {"options.core.checkpoint", "skills.trained", "skills.base", "worlds.kitchen"} <= imports_of(
        ROOT / "skillworks" / "tasks" / "kitchen" / "skills.py")  # lazy and absolute imports
    assert {"skills.dmp"} <= imports_of(ROOT / "skills" / "velocity.py")  # relative
    probe = ROOT / "skills" / "probe.py"
    source = ("from options.option import Option\nfrom options.core import checkpoint\nfrom . import trained\n"
              "def f():\n    import examples.hallway\n    from skillworks.runs import RunFolder\n")
    assert violations(probe, source) == [
        "examples.hallway (nothing imports examples)",
        f"options.option (skills uses only the kernel, {KERNEL}, of options)",
        "skillworks.runs (skills imports options and worlds only)"]
    assert violations(ROOT / "worlds" / "probe.py", "from ..options.core import values\n") == [
        "options.core.values (worlds imports none of ours)"]
    assert violations(ROOT / "options" / "core" / "probe.py", "from ..option import Option\nfrom . import checks\n") == [
        "options.option (the kernel imports only itself and worlds)"]
    assert violations(ROOT / "options" / "probe.py", "import skills.dmp\nimport worlds.grid\n") == [
        "skills.dmp (options imports only worlds)"]
    assert violations(ROOT / "skillworks" / "tasks" / "kitchen" / "probe.py",
                      "from skillworks.tasks.hallway import skills\nfrom . import options\n") == [
        "skillworks.tasks.hallway.skills (a task room imports no other room)"]


def test_every_task_family_has_a_room_and_the_generic_packages_none():
    import gymnasium as gym
    import worlds  # noqa: F401  (registers the worlds)
    assert {"hallway", "kitchen"} <= set(FAMILIES)
    world_files = {spec.entry_point.partition(":")[0] for spec in gym.registry.values()
                   if isinstance(spec.entry_point, str) and spec.entry_point.startswith("worlds.")}
    named = [_name(p) for p in _modules() if p.parts[len(ROOT.parts)] in ("options", "skills", "worlds")
             and any(f in part for part in p.relative_to(ROOT).with_suffix("").parts for f in FAMILIES)]
    assert named and all(m.startswith("worlds.") for m in named), f"task code outside its room: {named}"
    assert set(named) <= world_files, f"modules of worlds/ named after a task but holding no world: {set(named) - world_files}"


@pytest.mark.parametrize("path", _modules() + sorted((ROOT / "examples").glob("*.py")),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_modules_are_at_most_600_lines(path):
    assert len(path.read_text(encoding="utf-8").splitlines()) <= LINE_LIMIT


def test_examples_are_scripts_of_the_public_api():
    scripts = sorted((ROOT / "examples").glob("*.py"))
    assert {p.name for p in scripts} >= {"hallway.py", "kitchen.py"} and not (ROOT / "examples" / "__init__.py").exists()
    for path in scripts:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        assert ast.get_docstring(tree), path.name
        assert any(isinstance(n, ast.ClassDef) and any(getattr(d, "id", None) == "dataclass" for d in n.decorator_list)
                   for n in tree.body), f"{path.name}: its config is a dataclass"
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in OURS:
                assert node.level == 0 and not node.module.startswith("examples")
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private and not any(part.startswith("_") for part in node.module.split(".")), \
                    f"{path.name} imports private {node.module} {private}"


def _benchmark_files() -> list[Path]:
    """The benchmarks' own modules (not a virtualenv a benchmark made for its peer, ``benchmarks/.venv-*``)."""
    return sorted(p for p in (ROOT / "benchmarks").rglob("*.py")
                  if not any(part.startswith(".") for part in p.relative_to(ROOT / "benchmarks").parts))


def test_benchmarks_import_skillworks_not_examples():
    for path in _benchmark_files():
        assert not {m for m in imports_of(path) if m.startswith("examples")}, path.name


@pytest.mark.parametrize("path", _benchmark_files(), ids=lambda p: p.relative_to(ROOT / "benchmarks").as_posix())
def test_benchmarks_are_a_package_that_edits_no_path_and_imports_nothing_private_of_the_library(path):
    """``python -m benchmarks.bench_x``: siblings come as ``benchmarks.<module>``, never through ``sys.path``;
    of the library packages only public modules and names are imported."""
    assert (ROOT / "benchmarks" / "__init__.py").exists()
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr == "path" and getattr(node.value, "id", None) == "sys":
            pytest.fail(f"{path.name} uses sys.path (line {node.lineno})")
        if isinstance(node, ast.Import):
            for alias in node.names:
                assert not alias.name.startswith(("_", "bench_")), f"{path.name}: import {alias.name}"
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] in PACKAGES:
            private = [a.name for a in node.names if a.name.startswith("_")]
            assert not private and not any(part.startswith("_") for part in node.module.split(".")), \
                f"{path.name} imports private {node.module} {private}"


# --------------------------------------------------------------------------- the wheel

@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built offline from a copy of the source (so nothing is written into the checkout)."""
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md", "LICENSE", *PACKAGES):
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(ROOT / name, src / name)
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "-q", "-w", str(dist), str(src)], check=True, cwd=src)
    (found,) = dist.glob("skillworks-*.whl")
    return found


@pytest.mark.slow
def test_wheel_holds_the_four_packages_and_the_trained_skills(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")} == {
        "options", "skills", "skillworks", "worlds"}
    shipped = {p.relative_to(ROOT).as_posix() for p in (ROOT / "skills" / "trained").rglob("*")
               if p.suffix in (".npz", ".json")}
    assert shipped and shipped <= set(names)
    assert {"skillworks/sweep/__init__.py", "skillworks/tasks/hallway/experiment.py",
            "skills/trained/__init__.py"} <= set(names)
    entry = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "skillworks = skillworks.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


@pytest.mark.slow
def test_wheel_ships_the_license_and_the_typed_markers(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {f"{package}/py.typed" for package in PACKAGES} <= names
    (license_file,) = [n for n in names if n.split("/")[0].endswith(".dist-info") and n.endswith("/LICENSE")]
    assert "Copyright (c) 2026 the Skillworks authors" in zipfile.ZipFile(wheel).read(license_file).decode()
    metadata_file = next(n for n in names if n.endswith(".dist-info/METADATA"))
    metadata = zipfile.ZipFile(wheel).read(metadata_file).decode()
    assert "License-Expression: MIT" in metadata and "License-File: LICENSE" in metadata
    assert "Requires-Python: >=3.11" in metadata and "Classifier: Typing :: Typed" in metadata


@pytest.mark.slow
def test_installed_wheel_finds_its_skills_and_has_no_benchmarks(wheel, tmp_path):
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target", str(site),
                    str(wheel)], check=True)
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = ("import skillworks.tasks.hallway.skills, skillworks.tasks.kitchen.skills, skillworks; "
            f"assert skillworks.__file__.startswith({str(site)!r}); "
            "print(len(skillworks.tasks.hallway.skills.load_hallway_skills('dmp')[0]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "8", out.stderr
    out = subprocess.run([sys.executable, "-m", "skillworks.cli", "bench"], cwd=tmp_path, env=env,
                         capture_output=True, text=True)
    assert out.returncode == 2 and len(out.stderr.splitlines()) == 1, out.stderr
    assert "ship with the source, not the wheel" in out.stderr
    for args in (["hallway", "--seeds", "1", "--episodes", "5", "--no-planning", "--out", "grid"],
                 ["hallway", "--world", "continuous", "--seeds", "1", "--episodes", "3", "--eval-episodes", "1",
                  "--learners", "smdp_q", "--no-gif", "--heldout-starts", "2", "--out", "continuous"]):
        out = subprocess.run([sys.executable, "-m", "skillworks.cli", *args, "--quiet"], cwd=tmp_path, env=env,
                             capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        assert (tmp_path / args[-1] / "config.json").exists() and (tmp_path / args[-1] / "metrics.csv").exists()


def test_nothing_outside_the_tests_cites_files_that_are_not_in_the_repository():
    """The project states its facts and their public sources itself; no planning documents or tickets."""
    pattern = re.compile(r"SPEC|PEERS|deliverable|issue [0-9]")
    files = [ROOT / "README.md", ROOT / "pyproject.toml", ROOT / "mkdocs.yml",
             *(p for folder in (*PACKAGES, "docs", "benchmarks", "examples", ".ci")
               for p in (ROOT / folder).rglob("*")
               if p.is_file() and p.suffix in (".py", ".md", ".toml", ".yml", "")
               and not any(part.startswith(".venv") or part == "__pycache__" for part in p.parts))]
    hits = [f"{p.relative_to(ROOT)}:{n}" for p in files
            for n, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
            if pattern.search(line)]
    assert not hits, hits
