"""Worker processes end with their parent (skillworks.processes): SIGTERM and SIGKILL of `skillworks hallway`.

Each test starts ``skillworks hallway --workers 2 --no-vectorised`` in a subprocess with settings that keep it
busy for about a minute, waits until its two pool workers exist and some rows are written,
signals the parent, and polls (generous timeout, no timing assertion) until every worker is
gone.  The run folder must be intact: config.json unchanged, every row written before the
signal still there, and its lock free again (a new RunFolder opens it).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from skillworks.runs import CsvLog, RunFolder

ROOT = Path(__file__).resolve().parents[1]
POLL_TIMEOUT_S = 60.0

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def children(pid: int) -> set[int]:
    """Direct children of ``pid`` from /proc/<pid>/task/*/children."""
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out.update(int(c) for c in (task / "children").read_text().split())
        except OSError:
            pass
    return out


def alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def poll(condition, what: str, timeout: float = POLL_TIMEOUT_S):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def start_hallway(out: Path, log) -> subprocess.Popen:
    """The command, its output to ``log`` (a file, not a pipe: orphaned workers would hold a pipe open)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen(
        [sys.executable, "-m", "skillworks.cli", "hallway", "--workers", "2", "--out", str(out),
         "--goals", "G1", "--options", "A", "--seeds", "200", "--episodes", "300",
         "--no-planning", "--no-plots", "--quiet", "--no-vectorised"],  # one seed per pool worker
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=log)


def complete_rows(out: Path) -> list[dict]:
    path = out / "metrics.csv"
    return CsvLog(path).rows() if path.exists() else []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_workers_end_with_the_hallway_parent(tmp_path, sig):
    out = tmp_path / "run"
    with open(tmp_path / "stderr.txt", "wb") as log:
        proc = start_hallway(out, log)
    workers: set[int] = set()
    try:
        workers = poll(lambda: (lambda c: c if len(c) >= 2 else None)(children(proc.pid)), "two workers")
        before = poll(lambda: complete_rows(out) or None, "the first rows in metrics.csv")
        config = json.loads((out / "config.json").read_text())
        workers = workers | children(proc.pid)
        proc.send_signal(sig)
        proc.wait(timeout=POLL_TIMEOUT_S)
        poll(lambda: not any(alive(w) for w in workers), f"workers {sorted(workers)} to end")
    finally:                      # never leave a process behind, whatever failed
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for w in workers | children(proc.pid):
            if alive(w):
                os.kill(w, signal.SIGKILL)
    stderr = (tmp_path / "stderr.txt").read_text()
    if sig == signal.SIGTERM:     # handled: workers stopped, one line, status 128 + 15
        assert proc.returncode == 128 + signal.SIGTERM, stderr
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and "terminated by signal 15" in lines[0], stderr
    else:
        assert proc.returncode == -signal.SIGKILL
    assert json.loads((out / "config.json").read_text()) == config
    after = complete_rows(out)
    assert after[:len(before)] == before                      # nothing written before the signal was lost
    assert (out / "metrics.csv").read_bytes().endswith(b"\n")  # no torn row: whole batches only
    with RunFolder(out, config, tensorboard=False) as folder:  # the lock died with the processes
        assert folder.rows() == after


POPEN_PARENT = """
import sys, time
from skillworks.processes import popen
child = popen([sys.executable, "-c", "import time; time.sleep(600)"])
print(child.pid, flush=True)
time.sleep(600)
"""


def test_popen_child_ends_when_its_parent_is_killed():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    parent = subprocess.Popen([sys.executable, "-c", POPEN_PARENT], stdout=subprocess.PIPE, text=True, env=env)
    child = None
    try:
        child = int(parent.stdout.readline())
        assert alive(child)
        parent.kill()
        parent.wait(timeout=POLL_TIMEOUT_S)
        poll(lambda: not alive(child), f"child {child} to end")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stdout.close()
        if child is not None and alive(child):
            os.kill(child, signal.SIGKILL)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_bench_script_ends_with_skillworks_bench(tmp_path, sig):
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "__init__.py").write_text("")          # a package, as the checkout's own
    (tmp_path / "benchmarks" / "bench_slow.py").write_text(
        '"""A benchmark that never ends."""\nimport os, time\n'
        'open("started", "w").write(str(os.getpid()))\ntime.sleep(600)\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    with open(tmp_path / "stderr.txt", "wb") as log:
        bench = subprocess.Popen([sys.executable, "-m", "skillworks.bench", "slow", "--out", str(tmp_path / "out"),
                                  "--quiet"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=log)
    script = None
    try:
        script = poll(lambda: (tmp_path / "started").exists() and int((tmp_path / "started").read_text() or 0),
                      "the benchmark script to start")
        bench.send_signal(sig)
        bench.wait(timeout=POLL_TIMEOUT_S)
        poll(lambda: not alive(script), f"benchmark script {script} to end")
    finally:
        if bench.poll() is None:
            bench.kill()
            bench.wait()
        if script and alive(script):
            os.kill(script, signal.SIGKILL)
    if sig == signal.SIGTERM:
        assert bench.returncode == 128 + signal.SIGTERM, (tmp_path / "stderr.txt").read_text()


def test_pool_map_gives_the_inline_results_in_order_from_worker_processes():
    from skillworks.processes import pool_map

    jobs = [-3, 1, -2, 5]
    assert pool_map(abs, jobs, workers=2) == pool_map(abs, jobs, workers=1) == [3, 1, 2, 5]
    assert os.getpid() not in pool_map(_pid, [0, 0], workers=2)     # two jobs: in worker processes
    assert pool_map(_pid, [0], workers=2) == [os.getpid()]          # one job runs here, no pool


def _pid(_):
    return os.getpid()
