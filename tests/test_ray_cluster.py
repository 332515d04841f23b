"""The Ray sweep backend on a real Ray cluster: a head node started by ``ray start``, sweeps run
through ``python -m skillworks.sweep --backend ray --ray-address 127.0.0.1:<port>``.

A worker SIGKILLed in the middle of a run is re-run by Ray (``max_retries``), so every
(variant, seed) has exactly one row, with the numbers of the local backend; an exception of
the run is not re-run by Ray and becomes a failed attempt in ``failures.csv``.  The head is
started with ``--block`` as the leader of a new session, which holds every process of the
cluster (GCS, raylet, agents, and the workers, each in a process group of its own): teardown
sends ``SIGTERM`` to the leader, then ``SIGKILL`` to each process of the session still there,
and checks with ``ps`` that none is left.

Authentication: Ray 2.61 authenticates every cluster with a token, and ``ray start --head``
refuses to start without one (Ray's documentation, "Ray token authentication": clusters not
started by ``ray.init()`` need a token made beforehand with ``ray get-auth-token --generate``).
The cluster here is set up as the README tells a user to: a HOME of its own, new and empty
(no ``~/.ray``, whatever this machine ran before), ``ray get-auth-token --generate`` in it, then
``ray start --head`` and every client with that HOME, so they share ``~/.ray/auth_token``.
Variables that would bypass it (``RAY_ADDRESS``, ``RAY_AUTH_*``) are removed.  Turning
authentication off (``RAY_AUTH_MODE=disabled``) would test a setup the README does not describe.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from skillworks.runs import CsvLog

ROOT = Path(__file__).resolve().parent.parent
SOCKET_PATH_MAX = 107          # sun_path of a Unix socket (Linux: 108 bytes with the NUL)
SESSION_SOCKET_CHARS = 64      # "/session_<date>_<time>_<µs>_<pid>/sockets/plasma_store" under --temp-dir


def ray_importable() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


requires_ray = pytest.mark.skipif(not ray_importable(), reason="ray is not importable (pip install 'skillworks[ray]')")


# --------------------------------------------------------------------------- the swept example

@dataclass
class SlowConfig:
    seed: int = 0
    steps: int = 5
    delay: float = 0.3         # seconds per step: a run lasts steps × delay, long enough to be killed
    scale: float = 1.0
    fail: bool = False         # raise after the steps (an application error)
    calls: str = ""            # folder where each call leaves a file naming its seed, scale and pid


def run(config: SlowConfig, run_dir=None) -> dict:
    """A seeded Gaussian walk, ``x_t = scale · z_t`` with ``z_t ~ N(0, 1)`` from ``default_rng(seed)``."""
    if config.calls:
        name = f"seed{config.seed}_scale{config.scale}_pid{os.getpid()}_{uuid.uuid4().hex[:8]}"
        (Path(config.calls) / name).write_text("")
    rng = np.random.default_rng(config.seed)
    values = []
    for _ in range(config.steps):
        values.append(float(config.scale * rng.normal()))
        time.sleep(config.delay)
    if config.fail:
        raise RuntimeError(f"application error at seed {config.seed}")
    return {"final": values[-1], "mean": float(np.mean(values)), "walk": values}


def calls(folder: Path) -> list[tuple[int, float, int, float]]:
    """(seed, scale, pid, age in seconds) of every call of :func:`run` that left a file in ``folder``."""
    out = []
    for path in folder.iterdir():
        seed, scale, pid, _ = path.name.split("_")
        out.append((int(seed[4:]), float(scale[5:]), int(pid[3:]), time.time() - path.stat().st_mtime))
    return out


# --------------------------------------------------------------------------- the cluster

def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def processes() -> list[tuple[int, int, str]]:
    """(pid, session id, command line) of every process, from ``ps``."""
    lines = subprocess.run(["ps", "-eo", "pid=,sid=,args="], capture_output=True, text=True, check=True).stdout
    out = []
    for line in lines.splitlines():
        pid, sid, *args = line.split(None, 2)
        out.append((int(pid), int(sid), args[0] if args else ""))
    return out


def cluster_processes(session: int, temp_dir: Path) -> list[tuple[int, str]]:
    """(pid, command line) of the processes in ``session`` or naming ``temp_dir``."""
    return [(pid, args) for pid, sid, args in processes() if sid == session or str(temp_dir) in args]


@dataclass
class Cluster:
    address: str
    session: int               # session of the head's ``ray start --block``: every process of the cluster
    env: dict[str, str]        # the environment of the head and of its clients (HOME holds the token)
    client_address: str        # ray://127.0.0.1:<port> of the head's Ray Client server
    temp_dir: Path             # --temp-dir of the head: its session logs


def ray_cli() -> str:
    path = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray")
    if path is None:
        pytest.skip("the ray command is not on PATH")
    return path


def ray_env(home: Path) -> dict[str, str]:
    """This process's environment with ``HOME=home`` and none of Ray's address or token variables."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS" and not k.startswith("RAY_AUTH")}
    home.mkdir(parents=True, exist_ok=True)
    return {**env, "HOME": str(home), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0"}


def generate_token(env: dict[str, str]) -> str:
    """``ray get-auth-token --generate`` (the README's line) in ``env``'s HOME: the token it printed."""
    out = subprocess.run([ray_cli(), "get-auth-token", "--generate"], env=env, capture_output=True, text=True,
                         timeout=60, check=True)
    token = (Path(env["HOME"]) / ".ray" / "auth_token").read_text().strip()
    assert out.stdout.strip() == token and token
    return token


def start_head(temp_dir: Path, env: dict[str, str]) -> tuple[subprocess.Popen, str, str]:
    """``ray start --head --block`` on free ports, as the leader of a new session: its address and Ray Client's."""
    port, client_port = free_port(), free_port()
    command = [ray_cli(), "start", "--head", "--block", "--node-ip-address", "127.0.0.1", "--port", str(port),
               "--ray-client-server-port", str(client_port), "--num-cpus", "2", "--disable-usage-stats",
               "--include-dashboard", "false", "--include-log-monitor", "false",
               "--object-store-memory", str(100 * 2**20), "--temp-dir", str(temp_dir)]
    log = open(temp_dir / "ray-start.log", "wb")
    head = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    log.close()
    return head, f"127.0.0.1:{port}", f"ray://127.0.0.1:{client_port}"


def wait_ready(head: subprocess.Popen, temp_dir: Path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    log = temp_dir / "ray-start.log"
    while time.monotonic() < deadline:
        text = log.read_text(errors="replace")
        if "Ray runtime started" in text:
            return
        if head.poll() is not None:
            raise RuntimeError(f"ray start exited with {head.returncode}:\n{text[-3000:]}")
        time.sleep(0.2)
    raise RuntimeError(f"ray start not ready after {timeout} s:\n{log.read_text(errors='replace')[-3000:]}")


def stop_head(head: subprocess.Popen) -> None:
    """SIGTERM to ``ray start --block`` (it stops what it started), then SIGKILL to each process of its session left."""
    if head.poll() is None:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=20)
        except subprocess.TimeoutExpired:
            pass
    deadline = time.monotonic() + 10
    while any(sid == head.pid for _, sid, _ in processes()) and time.monotonic() < deadline:
        time.sleep(0.2)
    for pid, sid, _ in processes():
        if sid == head.pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    head.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    base = tmp_path_factory.mktemp("ray")
    own_temp = len(str(base)) + SESSION_SOCKET_CHARS > SOCKET_PATH_MAX
    temp_dir = Path(tempfile.mkdtemp(prefix="swray-")) if own_temp else base
    env = ray_env(base / "home")
    generate_token(env)
    head, address, client_address = start_head(temp_dir, env)
    try:
        wait_ready(head, temp_dir)
        yield Cluster(address, head.pid, env, client_address, temp_dir)
    finally:
        stop_head(head)
        left = cluster_processes(head.pid, temp_dir)
        deadline = time.monotonic() + 5
        while left and time.monotonic() < deadline:   # SIGKILLed processes are reaped by their new parent
            time.sleep(0.2)
            left = cluster_processes(head.pid, temp_dir)
        if own_temp:
            shutil.rmtree(temp_dir, ignore_errors=True)
        assert not left, f"processes of the Ray cluster left after teardown: {left}"


# --------------------------------------------------------------------------- the sweeps

GOOD = {"narrow": 0.5, "wide": 2.0}   # variant → scale: runs of 1.5 s; "broken" (scale -1) raises at once
SEEDS = range(3)


def write_spec(folder: Path, calls_dir: Path) -> Path:
    data = {"example": "tests.test_ray_cluster:run", "seeds": len(SEEDS), "retries": 0,
            "base": {"steps": 5, "delay": 0.3, "calls": str(calls_dir)},
            "variants": {**{name: {"scale": scale} for name, scale in GOOD.items()},
                         "broken": {"scale": -1.0, "fail": True, "steps": 1, "delay": 0.0}}}
    folder.mkdir(parents=True)
    calls_dir.mkdir()
    path = folder / "sweep.json"
    path.write_text(json.dumps(data))
    return path


def with_root(env: dict[str, str]) -> dict[str, str]:
    """``env`` with this checkout first on PYTHONPATH (the swept example lives in the tests)."""
    path = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return {**env, "PYTHONPATH": path}


def start_sweep(spec: Path, out: Path, *extra: str, env: dict[str, str]) -> subprocess.Popen:
    """``python -m skillworks.sweep`` (the command line ``skillworks ablate FILE`` also runs) as a subprocess."""
    env = with_root(env)
    return subprocess.Popen([sys.executable, "-m", "skillworks.sweep", str(spec), "--out", str(out), "--quiet",
                             "--no-tensorboard", *extra],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def session_of(pid: int) -> int | None:
    try:
        return os.getsid(pid)
    except ProcessLookupError:
        return None


def kill_a_running_worker(calls_dir: Path, session: int, driver: subprocess.Popen) -> tuple[int, float, int] | None:
    """SIGKILL a worker of the cluster 0.3 s into one of its 1.5 s runs: (seed, scale, pid) of that run."""
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and driver.poll() is None:
        for seed, scale, pid, age in calls(calls_dir):   # a run started < 0.5 s ago on a live worker
            if scale in GOOD.values() and age < 0.5 and session_of(pid) == session:
                time.sleep(0.3)
                os.kill(pid, signal.SIGKILL)
                return seed, scale, pid
        time.sleep(0.05)
    return None


@dataclass
class Sweeps:
    """The same sweep run by the local backend and by the Ray backend with one worker killed."""

    local: Path
    ray: Path
    ray_calls: Path
    killed: tuple[int, float, int] | None
    outputs: dict[str, tuple[int, str, str]]          # backend → (exit status, stdout, stderr)


@pytest.fixture(scope="module")
def sweeps(cluster, tmp_path_factory) -> Sweeps:
    base = tmp_path_factory.mktemp("sweeps")
    local = start_sweep(write_spec(base / "local-spec", base / "local-calls"), base / "local", "--workers", "2",
                        env=cluster.env)
    ray_spec = write_spec(base / "ray-spec", base / "ray-calls")
    driver = start_sweep(ray_spec, base / "ray", "--backend", "ray", "--ray-address", cluster.address,
                         env=cluster.env)
    outputs = {}
    try:
        killed = kill_a_running_worker(base / "ray-calls", cluster.session, driver)
        for name, process in (("local", local), ("ray", driver)):
            stdout, stderr = process.communicate(timeout=120)
            outputs[name] = (process.returncode, stdout, stderr)
    finally:
        for process in (local, driver):
            if process.poll() is None:
                process.kill()
                process.wait()
    return Sweeps(base / "local", base / "ray", base / "ray-calls", killed, outputs)


def rows_by_key(out: Path) -> dict[tuple[str, int], dict]:
    """Rows of ``results.csv`` by (variant, seed), without timing and attempt columns; fails on a duplicate."""
    keyed = {}
    for r in CsvLog(out / "results.csv").rows():
        key = (str(r["variant"]), int(r["seed"]))
        assert key not in keyed, f"duplicate row for {key}"
        keyed[key] = {k: v for k, v in r.items() if k not in ("seconds", "attempts")}
    return keyed


def walks(out: Path) -> dict[tuple[str, int], list[float]]:
    return {(p.parent.parent.name, int(p.parent.name[5:])): json.loads(p.read_text())["curves"]["walk"]
            for p in sorted((out / "runs").glob("*/seed_*/result.json"))}


def failures(out: Path) -> list[tuple[str, int, int, str]]:
    return sorted((str(r["variant"]), int(r["seed"]), int(r["attempt"]), r["error"])
                  for r in CsvLog(out / "failures.csv").rows())


# --------------------------------------------------------------------------- tests

@pytest.mark.slow
@requires_ray
def test_every_run_has_one_row_equal_to_the_local_backend_despite_a_killed_worker(sweeps):
    assert sweeps.killed is not None, "no Ray worker of the cluster was seen running a task"
    assert session_of(sweeps.killed[2]) is None, "the SIGKILLed worker is still alive"
    for name, (code, stdout, stderr) in sweeps.outputs.items():
        assert code == 1, f"{name}: {stderr[-3000:]}"                      # the broken variant fails
        assert "6/9 runs" in stdout, f"{name}: {stdout[-2000:]}"
    expected = rows_by_key(sweeps.local)
    assert set(expected) == {(v, s) for v in GOOD for s in SEEDS}
    assert rows_by_key(sweeps.ray) == expected
    assert walks(sweeps.ray) == walks(sweeps.local)
    rng = np.random.default_rng(2)                  # independent truth: one walk from its definition
    assert walks(sweeps.ray)[("wide", 2)] == [2.0 * rng.normal() for _ in range(5)]
    # Ray's re-run is inside the one task the runner submitted: one attempt, no failure row for it
    assert {int(r["attempts"]) for r in CsvLog(sweeps.ray / "results.csv").rows()} == {1}
    assert "6 of 9 runs finished" in (sweeps.ray / "summary.md").read_text()


@pytest.mark.slow
@requires_ray
def test_the_killed_run_is_rerun_once_by_ray_and_no_other_run_is(sweeps):
    assert sweeps.killed is not None, "no Ray worker of the cluster was seen running a task"
    seen = [(seed, scale) for seed, scale, _, _ in calls(sweeps.ray_calls)]
    every = [(s, c) for s in SEEDS for c in (*GOOD.values(), -1.0)]
    assert {key: seen.count(key) for key in every} == {key: 2 if key == sweeps.killed[:2] else 1 for key in every}
    assert len(seen) == len(every) + 1


@pytest.mark.slow
@requires_ray
def test_an_application_error_is_not_rerun_by_ray_and_becomes_a_failure_row(sweeps):
    rows = failures(sweeps.ray)
    assert [(v, s, a) for v, s, a, _ in rows] == [("broken", s, 1) for s in SEEDS]
    assert all("RuntimeError: application error at seed" in error for *_, error in rows)
    assert rows == failures(sweeps.local)
    assert "FAILED broken seed 0" in sweeps.outputs["ray"][2]


def test_rerun_of_a_finished_task_keeps_the_folder_and_returns_the_same_record(tmp_path):
    # Ray re-runs a task whose worker died after the run folder was renamed into place but before
    # the reply reached the driver: the re-run must leave that folder alone and reply the same numbers
    from skillworks.sweep.tasks import Task, execute

    calls_dir = tmp_path / "calls"
    calls_dir.mkdir()
    (tmp_path / "sweep_id").write_text(json.dumps({"id": "abc"}))
    fields = {"seed": 4, "steps": 3, "delay": 0.0, "scale": 3.0, "calls": str(calls_dir)}
    task = Task("tests.test_ray_cluster:run", "v", 4, fields, str(tmp_path), "abc", 1, False)
    first = execute(task)
    final = tmp_path / "runs" / "v" / "seed_4"
    before = (final / "result.json").read_text()
    again = execute(task)
    assert first["ok"] and again["ok"] and again["files"] is None
    assert again["record"]["scalars"] == first["record"]["scalars"] == json.loads(before)["scalars"]
    rng = np.random.default_rng(4)
    assert first["record"]["curves"]["walk"] == [3.0 * rng.normal() for _ in range(3)]
    assert (final / "result.json").read_text() == before
    assert sorted(p.name for p in final.parent.iterdir()) == ["seed_4"]       # no partial folder left
    assert len(calls(calls_dir)) == 2


def test_ray_backend_rejects_a_negative_retry_count():
    from skillworks.sweep.backends import RayBackend

    with pytest.raises(ValueError, match=r"RayBackend: max_retries = -1: must be an integer in \[0, 100\]"):
        RayBackend(None, None, max_retries=-1)


# --------------------------------------------------------------------------- addresses and tokens

def test_a_sweep_at_an_address_where_nothing_listens_stops_at_once_naming_it(tmp_path):
    spec = write_spec(tmp_path / "spec", tmp_path / "calls")
    address = f"127.0.0.1:{free_port()}"             # bound, then released: nothing listens there
    start = time.monotonic()
    driver = start_sweep(spec, tmp_path / "out", "--backend", "ray", "--ray-address", address,
                         env=ray_env(tmp_path / "home"))
    stdout, stderr = driver.communicate(timeout=60)
    assert time.monotonic() - start < 30
    assert driver.returncode == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and f"no Ray cluster at {address}" in lines[0], stderr
    assert not (tmp_path / "out").exists()            # refused before anything is written


@pytest.mark.parametrize("address, message", [
    ("head", "is not host:port, ray://host:port or auto"),
    ("ray://head:port", "is not host:port, ray://host:port or auto"),
])
def test_a_malformed_ray_address_is_a_config_error(address, message):
    from skillworks.sweep.backends import check_ray_address
    from skillworks.sweep.spec import SweepConfigError

    with pytest.raises(SweepConfigError, match=re.escape(message)):
        check_ray_address(address)


@pytest.mark.slow
@requires_ray
def test_a_client_without_the_clusters_token_is_refused_in_one_line(cluster, tmp_path):
    spec = write_spec(tmp_path / "spec", tmp_path / "calls")
    driver = start_sweep(spec, tmp_path / "out", "--backend", "ray", "--ray-address", cluster.address,
                         env=ray_env(tmp_path / "home-without-token"))
    stdout, stderr = driver.communicate(timeout=60)
    assert driver.returncode == 2, stderr[-3000:]
    lines = [line for line in stderr.splitlines() if line.startswith("python -m skillworks.sweep: error:")]
    assert len(lines) == 1 and f"the Ray cluster at {cluster.address}: token authentication failed" in lines[0]
    assert "ray get-auth-token --generate" in lines[0]
    assert not list(calls(tmp_path / "calls"))        # no run started


def readme_ray_lines() -> list[str]:
    """The README's Ray block: its ``ray …`` and ``skillworks …`` lines, comments dropped."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = [b for b in re.findall(r"```bash\n(.*?)```", text, re.S) if "--backend ray" in b]
    assert len(blocks) == 1, "the README has one block of Ray commands"
    return [" ".join(shlex.split(line, comments=True)) for line in blocks[0].splitlines() if line.strip()]


def test_the_readme_ray_block_makes_a_token_starts_a_head_and_runs_a_suite():
    lines = readme_ray_lines()
    assert lines[0] == "ray get-auth-token --generate"
    assert lines[1].startswith("ray start --head --port 6379")
    assert lines[2].startswith("skillworks ablate") and "--ray-address <head-ip>:6379" in lines[2]


CLIENT_SERVER_FAILED = "Starting Ray client server failed"


def client_server_logs(temp_dir: Path) -> str:
    """The tails of the head's ``ray_client_server_*`` logs (Ray Client's per-client servers)."""
    paths = sorted(temp_dir.glob("session_*/logs/ray_client_server_*"))
    return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-1500:]}" for p in paths) or "(no logs found)"


@pytest.mark.slow
@requires_ray
def test_every_documented_cluster_line_runs_on_the_cluster(cluster, tmp_path):
    """Each ``--ray-address <head-ip>…`` line of the README and the docs, with this cluster's address
    (``ray://`` through its Ray Client port), run small (:func:`tests.doc_lines.small`: one seed) in a
    folder holding the ``my.toml`` the sweep guide wrote a few lines before: every variant has its row."""
    from tests.doc_lines import cli_lines, small

    lines = [line for line in cli_lines() if line.has_placeholder]
    assert len(lines) >= 2
    work = tmp_path / "work"
    work.mkdir()
    env = {**with_root(cluster.env), "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]])}
    made = subprocess.run(["skillworks", "ablate", "hallway-options", "--print"], cwd=work, env=env,
                          capture_output=True, text=True, check=True)
    (work / "my.toml").write_text(made.stdout)
    failures = []
    for i, line in enumerate(lines):
        words = [w.replace("ray://<head-ip>:10001", cluster.client_address).replace("<head-ip>:6379", cluster.address)
                 for w in small(line)]
        out_dir = work / f"sweep-{i}"
        if "--out" in words:                                         # each line into a folder of its own
            del words[words.index("--out"):words.index("--out") + 2]
        command = words + ["--out", str(out_dir), "--quiet", "--no-tensorboard"]
        out = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True, timeout=600)
        if out.returncode != 0 and CLIENT_SERVER_FAILED in out.stderr:
            # Ray Client's per-client server process sometimes dies at start on a loaded machine (Ray's own
            # proxier, before any run of ours): its log goes into the message, and the line is tried once more
            logs = client_server_logs(cluster.temp_dir)
            out = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True, timeout=600)
            if out.returncode != 0:
                failures.append(f"{line}\n  Ray Client server logs of the first try:\n{logs}")
        if out.returncode != 0:
            failures.append(f"{line}\n  exit {out.returncode}: {out.stderr[-2000:]}")
            continue
        spec = json.loads((out_dir / "config.json").read_text())
        rows = {(str(r["variant"]), int(r["seed"])) for r in CsvLog(out_dir / "results.csv").rows()}
        if rows != {(v, s) for v in spec["variants"] for s in spec["seeds"]}:
            failures.append(f"{line}\n  rows {sorted(rows)}")
    assert not failures, "\n".join(failures)
