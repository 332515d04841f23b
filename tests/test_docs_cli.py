"""Every command line of the README and the docs runs, as a newcomer would paste it, made small.

The ``skillworks …`` lines of each document's ``bash`` blocks (:mod:`tests.doc_lines`) run in
order in a shell, in one new folder per document (a line may use a file an earlier line of
the same page wrote, as ``my.toml``), with a HOME of their own, and with one seed and a few
episodes added (:data:`tests.doc_lines.SMALL`).  Each must exit 0 and leave what it promises:

* an experiment: its run folder with ``summary.md``, ``config.json`` and ``metrics.csv``, and
  the GIF of the continuous hallway and of the kitchen;
* a sweep: ``results.csv`` with one row per variant and seed of the sweep, and ``summary.md``;
* ``--summarize``: the folder's ``summary.md``;
* ``--help``, ``--list``, ``--print``: its text (or the file it was redirected to), and no run folder.

``skillworks bench NAME`` lines check that ``NAME`` is a benchmark of this checkout rather than
run it (each is a run of up to 30 minutes against peers of the ``bench`` extra).  Lines with a
``<placeholder>`` need a Ray cluster: ``tests/test_ray_cluster.py`` runs each on one.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from skillworks.runs import CsvLog
from tests.doc_lines import DOCUMENTS, REDIRECTS, ROOT, Line, cli_lines, small

LINES = cli_lines()


def test_the_documents_have_command_lines_of_every_command():
    commands = {line.command for line in LINES}
    assert {"hallway", "hallway --world continuous", "kitchen", "option-learning", "option-critic", "course",
            "ablate", "bench", "sweep"} <= commands
    assert any(line.document.name == "README.md" for line in LINES)


def test_every_line_with_a_placeholder_is_a_ray_cluster_line():
    placeholders = [line for line in LINES if line.has_placeholder]
    assert placeholders and all(line.option("--ray-address") and line.command == "ablate" for line in placeholders), \
        [str(line) for line in placeholders]


def shell(words: list[str]) -> str:
    return " ".join(w if w in REDIRECTS else shlex.quote(w) for w in words)


def environment(folder: Path) -> dict[str, str]:
    """A newcomer's: a new HOME, caches in it, ``skillworks`` of this interpreter first on PATH, no Ray address."""
    home = folder / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS" and not k.startswith("RAY_AUTH")}
    return {**env, "HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache"), "MPLBACKEND": "Agg",
            "PATH": os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")]),
            "PYTHONPATH": os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)}


def run_folders(cwd: Path) -> set[Path]:
    return set((cwd / "runs").glob("*")) if (cwd / "runs").exists() else set()


def benchmark_names() -> set[str]:
    return {p.stem.removeprefix("bench_") for p in (ROOT / "benchmarks").glob("bench_*.py")}


def check(line: Line, cwd: Path, before: set[Path], out: subprocess.CompletedProcess) -> None:
    """What ``line`` promises, in ``cwd`` after it ran (``before``: the run folders there before it)."""
    new = run_folders(cwd) - before
    if line.prints_only:
        target = line.redirect_target()
        text = (cwd / target).read_text(encoding="utf-8") if target else out.stdout
        assert text.strip(), "printed nothing"
        if target and target.endswith(".toml"):
            assert tomllib.loads(text)["variants"]
        assert not new, f"wrote run folders {new}"
        return
    given = line.option("--out")
    if given is not None:
        folder = cwd / given
    else:
        assert len(new) == 1, f"expected one new run folder under runs/, found {sorted(new)}"
        folder = new.pop()
    assert (folder / "summary.md").read_text(encoding="utf-8").strip()
    if "--summarize" in line.words:
        return
    if line.command in ("ablate", "sweep"):
        spec = json.loads((folder / "config.json").read_text(encoding="utf-8"))
        rows = {(str(r["variant"]), int(r["seed"])) for r in CsvLog(folder / "results.csv").rows()}
        assert rows == {(v, s) for v in spec["variants"] for s in spec["seeds"]}
        return
    assert list(folder.rglob("config.json")) and list(folder.rglob("metrics.csv")), sorted(folder.rglob("*"))
    if line.command in ("hallway --world continuous", "kitchen"):
        assert list(folder.glob("*.gif")), f"no GIF in {folder}"


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize("document", [d for d in DOCUMENTS if any(line.document == d for line in LINES)],
                         ids=lambda d: str(d.relative_to(ROOT)))
def test_every_command_line_of_the_document_runs(document, tmp_path):
    env = environment(tmp_path)
    cwd = tmp_path / "work"
    cwd.mkdir()
    failures = []
    for line in (line for line in LINES if line.document == document and not line.has_placeholder):
        if line.command == "bench" and not line.prints_only:
            names = [w for w in line.words[2:] if not w.startswith("-")]
            missing = [n for n in names if n not in benchmark_names()]
            if not names or missing:
                failures.append(f"{line}\n  runs every benchmark, or names none of this checkout: {missing}")
            continue
        if "--backend" in line.words and not ray_available():
            continue
        before = run_folders(cwd)
        out = subprocess.run(shell(small(line)), shell=True, executable="/bin/bash", cwd=cwd, env=env,
                             capture_output=True, text=True, timeout=900)
        if out.returncode != 0:
            failures.append(f"{line}\n  exit {out.returncode}: {out.stderr.strip()[-2000:]}")
            continue
        try:
            check(line, cwd, before, out)
        except AssertionError as e:
            failures.append(f"{line}\n  {e}")
    assert not failures, "\n".join(failures)
