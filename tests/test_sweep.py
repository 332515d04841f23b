"""Sweep runner: validation before running, exact resume after SIGTERM/SIGKILL, retries, Ray = local.

The example swept here is the tiny fake below (``example = "tests.test_sweep:run"``), so these
tests do not depend on the speed of the real experiments.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

from skillworks.runs import CsvLog, RunFolder, RunFolderError
from skillworks.sweep import Sweep, SweepConfigError, SweepSpec, load_spec, resolve_example, summarize

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- the fake example

@dataclass
class FakeConfig:
    seed: int = 0
    episodes: int = 6
    drift: float = 0.1
    mode: Literal["up", "down"] = "up"
    delay: float = 0.0          # seconds per episode (makes a run slow enough to be killed mid-sweep)
    fail: str = ""              # "always": raise; "once:<dir>": raise on the first attempt only;
                                # "exit": seed 1's worker process dies
    sizes: tuple[int, ...] = (1, 2)

    def __post_init__(self):
        if self.episodes < 1:
            raise ValueError(f"episodes must be ≥ 1, got {self.episodes}")


def run(config: FakeConfig, run_dir=None, progress: bool = True) -> dict:
    """Deterministic random walk returns (same seed → same numbers), logged per episode."""
    rng = np.random.default_rng(config.seed)
    folder = RunFolder(run_dir, config, tensorboard=False)
    sign = 1.0 if config.mode == "up" else -1.0
    returns = []
    for episode in range(config.episodes):
        value = float(sign * config.drift * episode + rng.normal())
        folder.log(episode=episode, ret=value)
        returns.append(value)
        if config.delay:
            time.sleep(config.delay)
    if config.fail == "always":
        raise RuntimeError(f"boom at seed {config.seed}")
    if config.fail == "exit" and config.seed == 1:
        os._exit(3)                                          # the worker process dies, no exception
    if config.fail.startswith("once:"):
        marker = Path(config.fail[5:]) / f"failed-{config.seed}"
        if not marker.exists():
            marker.write_text("x")
            raise RuntimeError("transient failure")
    return {"final": returns[-1], "mean": float(np.mean(returns)), "returns": returns}


def run_keywords(config: FakeConfig, run_dir=None, *, tensorboard: bool = True) -> dict:
    """The fake example taking ``tensorboard=``: it returns what it was given as a column."""
    return {**run(config, run_dir), "tensorboard": tensorboard}


def spec_dict(**extra) -> dict:
    data = {"example": "tests.test_sweep:run", "seeds": 4, "base": {"episodes": 6},
            "variants": {"up": {"mode": "up"}, "down": {"mode": "down", "drift": 0.3}, "flat": {"drift": 0}}}
    data.update(extra)
    return data


def keyed(rows: list[dict]) -> dict[tuple, dict]:
    """Rows by (variant, seed), without the timing and attempt columns."""
    out = {}
    for r in rows:
        key = (str(r["variant"]), int(r["seed"]))
        assert key not in out, f"duplicate row for {key}"
        out[key] = {k: v for k, v in r.items() if k not in ("seconds", "attempts")}
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """An uninterrupted sweep's results."""
    out = tmp_path_factory.mktemp("reference")
    report = Sweep(SweepSpec.from_dict(spec_dict()), out, workers=2, progress=False).run()
    assert report["finished"] == 12 and not report["failed"]
    return keyed(CsvLog(out / "results.csv").rows())


# --------------------------------------------------------------------------- validation

def test_reference_sweep_matches_direct_runs(reference, tmp_path):
    # independent truth: call the example directly for one (variant, seed)
    direct = run(FakeConfig(seed=2, episodes=6, mode="down", drift=0.3), run_dir=tmp_path)
    assert reference[("down", 2)]["final"] == direct["final"]
    assert reference[("down", 2)]["mean"] == direct["mean"]
    assert set(reference) == {(v, s) for v in ("up", "down", "flat") for s in range(4)}


@pytest.mark.parametrize("variants, message", [
    ({"a": {"episods": 3}}, "unknown key 'episods'.*did you mean 'episodes'"),
    ({"a": {"episodes": "3"}}, r"\[variants\.a\] episodes: expected an int, got str"),
    ({"a": {"episodes": 2.5}}, "expected an int, got float"),
    ({"a": {"episodes": True}}, "expected an int, got bool"),
    ({"a": {"mode": "sideways"}}, "'sideways' is not one of"),
    ({"a": {"sizes": [1, "x"]}}, r"sizes\[1\]: expected an int"),
    ({"a": {"episodes": 0}}, "rejects these values: episodes must be"),
    ({"a": {"seed": 3}}, r"\[variants\.a\]: 'seed' is set by the top-level 'seeds'"),
    ({"bad/name": {}}, "variant name"),
])
def test_bad_variant_is_refused_before_anything_runs(tmp_path, variants, message):
    out = tmp_path / "sweep"
    with pytest.raises(SweepConfigError, match=message):
        Sweep(SweepSpec.from_dict(spec_dict(variants=variants)), out, progress=False)
    assert not out.exists()


@pytest.mark.parametrize("patch, message", [
    ({"seeds": 0}, "need at least one seed"),
    ({"seeds": [1, 1]}, "lists a seed twice"),
    ({"seeds": "ten"}, "'seeds' must be"),
    ({"retries": -1}, "'retries'"),
    ({"colour": 1}, r"unknown key\(s\) \['colour'\]"),
    ({"example": "no_such_example_xyz"}, "not allowed: name a registered experiment"),
    ({"example": "no_such_module_xyz:run"}, "unknown example"),
    ({"seeds": [0, -1]}, r"seeds\[1\] = -1: a seed must be an int ≥ 0"),
])
def test_bad_sweep_file_is_refused(tmp_path, patch, message):
    with pytest.raises(SweepConfigError, match=message):
        Sweep(SweepSpec.from_dict(spec_dict(**patch)), tmp_path / "s", progress=False)


@pytest.mark.parametrize("patch, message", [
    # a typo in [base] names [base], the key, the closest field and the fields one may set
    ({"base": {"episods": 3}}, r"^\[base\]: unknown key 'episods' for FakeConfig \(did you mean 'episodes'\?\); "
                               r"fields are \['delay', 'drift', 'episodes', 'fail', 'mode', 'sizes'\]$"),
    ({"base": {"mode": "sideways"}}, r"^\[base\] mode: 'sideways' is not one of \['up', 'down'\]$"),
    ({"base": {"drift": "x"}}, r"^\[base\] drift: expected a float, got str 'x'$"),
    # a value [base] alone is refused for is charged to [base], not to the first variant
    ({"base": {"episodes": 0}}, r"^\[base\]: FakeConfig rejects these values: episodes must be ≥ 1, got 0$"),
    # a typo in a variant names that variant, quoted as TOML quotes it
    ({"variants": {"ok": {}, "A+H": {"moed": "up"}}}, r"^\[variants\.\"A\+H\"\]: unknown key 'moed' .*'mode'"),
    ({"variants": {"ok": {}, "v2": {"episodes": 0}}}, r"^\[variants\.v2\]: FakeConfig rejects these values"),
])
def test_errors_name_the_section_the_key_and_the_choices(patch, message):
    with pytest.raises(SweepConfigError, match=message):
        SweepSpec.from_dict(spec_dict(**patch)).configs()


def test_a_variant_that_repairs_base_is_charged_to_the_variant_that_breaks_it():
    data = spec_dict(base={"episodes": 0}, variants={"fixed": {"episodes": 3}})
    assert {c.episodes for c in SweepSpec.from_dict(data).configs().values()} == {3}
    data = spec_dict(variants={"fine": {}, "bad": {"episodes": -2}})
    with pytest.raises(SweepConfigError, match=r"^\[variants\.bad\]: FakeConfig rejects these values: episodes "
                                               r"must be ≥ 1, got -2$"):
        SweepSpec.from_dict(data).configs()


@pytest.mark.parametrize("patch, message", [
    ({"base": {"seeds": 1}}, r"sweep: \[base\]: 'seeds' may not be set here: the top-level 'seeds' are the "
                             r"sweep's seeds .* write the sweep's seeds at the top level, e.g. seeds = 10"),
    ({"variants": {"a": {"seeds": 3}}}, r"\[variants\.a\]: 'seeds' may not be set here"),
    ({"base": {"seed": 4}}, r"\[base\]: 'seed' is set by the top-level 'seeds' .* e\.g\. seeds = \[4\]"),
    ({"seed_field": "drift", "base": {"drift": 0.5}}, r"\[base\]: 'drift' is set by the top-level 'seeds'"),
    ({"seed": 3}, r"unknown key\(s\) \['seed'\] at the top level \(did you mean 'seeds'\?\).*config fields go "
                  r"in \[base\] or \[variants\.<name>\]"),
    ({"episodes": 3}, r"unknown key\(s\) \['episodes'\] at the top level; .*config fields go in \[base\]"),
])
def test_seeds_have_one_meaning_and_other_spellings_say_what_to_write(patch, message):
    with pytest.raises(SweepConfigError, match=message):
        SweepSpec.from_dict(spec_dict(**patch))


def test_each_cell_runs_one_seed_of_the_sweep():
    from skillworks.tasks.hallway.experiment import HallwayConfig

    data = {"example": "hallway", "seeds": [3, 5], "base": {"episodes": 7}, "variants": {"A": {"option_sets": ["A"]}}}
    configs = SweepSpec.from_dict(data).configs()
    assert configs == {("A", s): HallwayConfig(option_sets=("A",), episodes=7, seeds=1, seed=s) for s in (3, 5)}
    with pytest.raises(SweepConfigError, match=r"fields are \[.*'episodes'.*\]$") as info:
        SweepSpec.from_dict({**data, "base": {"episode": 7}}).configs()
    assert "'seed'" not in str(info.value) and "'seeds'" not in str(info.value)   # not offered: the sweep sets them
    # a config without a seeds field is left as it is
    assert all(not hasattr(c, "seeds") for c in SweepSpec.from_dict(spec_dict()).configs().values())


def test_to_toml_writes_range_seeds_as_a_count(tmp_path):
    for seeds, written in ((4, "seeds = 4\n"), ([0, 3, 7], "seeds = [\n    0,\n    3,\n    7,\n]\n")):
        spec = SweepSpec.from_dict(spec_dict(seeds=seeds, name="t"))
        text = spec.to_toml()
        assert written in text
        (tmp_path / "t.toml").write_text(text)
        assert load_spec(tmp_path / "t.toml") == spec


def test_toml_and_json_files_parse_to_the_same_spec(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text('example = "tests.test_sweep:run"\nseeds = 4\n[base]\nepisodes = 6\n'
                    '[variants.up]\nmode = "up"\n[variants.down]\nmode = "down"\ndrift = 0.3\n'
                    '[variants.flat]\ndrift = 0\n')
    js = tmp_path / "s.json"
    js.write_text(json.dumps(spec_dict()))
    assert load_spec(toml) == load_spec(js) == SweepSpec.from_dict(spec_dict())
    broken = tmp_path / "b.toml"
    broken.write_text("seeds = [1,\n")
    with pytest.raises(SweepConfigError, match="cannot parse"):
        load_spec(broken)


def test_resolve_example_finds_run_and_config():
    fn, cls = resolve_example("tests.test_sweep:run")
    assert fn.__name__ == "run" and cls.__name__ == "FakeConfig"


def test_folder_is_not_reused_for_another_spec(tmp_path, reference):
    out = tmp_path / "s"
    Sweep(SweepSpec.from_dict(spec_dict(seeds=1)), out, workers=1, progress=False).run()
    with pytest.raises(RunFolderError, match="different config"):
        Sweep(SweepSpec.from_dict(spec_dict(seeds=2)), out, workers=1, progress=False).run()


# --------------------------------------------------------------------------- kill and resume

def _spawn_sweep(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    spec = tmp_path / "slow.json"
    spec.write_text(json.dumps(spec_dict(base={"episodes": 6, "delay": 0.08})))
    out = tmp_path / "sweep"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "skillworks.sweep", str(spec), "--out", str(out),
                             "--workers", "2", "--quiet"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return proc, out


def _wait_for_rows(proc: subprocess.Popen, path: Path, n: int) -> int:
    """Poll results.csv until it has ≥ n rows (no timing assumption: waits on the file).

    Counts complete lines without opening a ``CsvLog``, which would repair (truncate) a
    line the runner is still writing.
    """
    while True:
        rows = max(path.read_bytes().count(b"\n") - 1, 0) if path.exists() else 0
        if rows >= n:
            return rows
        if proc.poll() is not None:
            raise AssertionError(f"sweep exited early: {proc.stderr.read().decode()}")
        time.sleep(0.005)


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _all_gone(pids: list[int], polls: int = 2000) -> bool:
    """True once none of ``pids`` is alive (zombies count as gone); polls the process table."""
    for _ in range(polls):
        alive = []
        for pid in pids:
            try:
                alive += [pid] if Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z" else []
            except (FileNotFoundError, IndexError):
                pass
        if not alive:
            return True
        time.sleep(0.005)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc and PR_SET_PDEATHSIG")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_sweep_resumes_without_losing_or_duplicating_rows(tmp_path, reference, sig):
    proc, out = _spawn_sweep(tmp_path)
    _wait_for_rows(proc, out / "results.csv", 3)
    workers = _children(proc.pid)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    assert proc.returncode != 0
    assert workers and _all_gone(workers)       # the runner's workers die with it, even on SIGKILL
    before = CsvLog(out / "results.csv").rows()
    assert 3 <= len(before) < 12, "the sweep finished before it could be interrupted"
    report = Sweep(load_spec(tmp_path / "slow.json"), out, workers=2, progress=False).run()
    assert report["finished"] == 12 and not report["failed"]
    after = CsvLog(out / "results.csv").rows()
    assert keyed(after) == reference            # every (variant, seed) exactly once, same numbers
    assert after[: len(before)] == before       # nothing already written was rewritten
    assert not list((out / "runs").glob("*/*.partial-*"))
    for variant, seed in reference:             # per-episode metrics complete, not duplicated
        episodes = [r["episode"] for r in CsvLog(out / "runs" / variant / f"seed_{seed}" / "metrics.csv").rows()]
        assert episodes == list(range(6))


def test_finished_run_without_row_is_adopted_not_rerun(tmp_path, reference):
    out = tmp_path / "s"
    spec = SweepSpec.from_dict(spec_dict())
    Sweep(spec, out, workers=2, progress=False).run()
    # simulate a kill between a worker's rename and the runner's row: drop the last rows
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:-2]) + lines[-2][:5])   # + a torn line
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/*/metrics.csv")}
    report = Sweep(spec, out, workers=2, progress=False).run()
    assert report["finished"] == 12
    assert keyed(CsvLog(out / "results.csv").rows()) == reference
    assert mtimes == {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/*/metrics.csv")}


# --------------------------------------------------------------------------- failures

def test_failing_worker_is_recorded_retried_and_others_finish(tmp_path, reference):
    flaky = tmp_path / "flaky"
    flaky.mkdir()
    data = spec_dict(retries=1)
    data["variants"]["broken"] = {"fail": "always"}
    data["variants"]["flaky"] = {"fail": f"once:{flaky}"}
    out = tmp_path / "s"
    report = Sweep(SweepSpec.from_dict(data), out, workers=2, progress=False).run()
    assert report["failed"] == [("broken", s) for s in range(4)]
    assert "RuntimeError: boom at seed" in report["errors"][("broken", 0)]
    rows = keyed(CsvLog(out / "results.csv").rows())
    assert {k: v for k, v in rows.items() if k[0] != "flaky"} == reference
    flaky_rows = {k: v for k, v in rows.items() if k[0] == "flaky"}
    assert len(flaky_rows) == 4                 # succeeded on the retry
    failures = CsvLog(out / "failures.csv").rows()
    assert sorted((r["variant"], r["seed"], r["attempt"]) for r in failures) == sorted(
        [("broken", s, a) for s in range(4) for a in (1, 2)] + [("flaky", s, 1) for s in range(4)])
    assert "boom at seed 3" in (out / "failures" / "broken-seed3-attempt2.txt").read_text()
    attempts = {(r["variant"], r["seed"]): r["attempts"] for r in CsvLog(out / "results.csv").rows()}
    assert attempts[("flaky", 0)] == 2 and attempts[("up", 0)] == 1
    assert "16 of 20 runs finished" in (out / "summary.md").read_text()


def test_a_run_over_the_timeout_is_stopped_recorded_and_the_others_finish(tmp_path, reference):
    """``timeout``: a run still going is killed with its worker and charged a failed attempt; none is left."""
    data = spec_dict(seeds=2)
    data["variants"]["stuck"] = {"delay": 60.0}                   # 6 episodes of a minute each
    out = tmp_path / "s"
    before = set(_children(os.getpid()))
    report = Sweep(SweepSpec.from_dict(data), out, workers=2, progress=False, timeout=2.0).run()
    assert report["failed"] == [("stuck", 0), ("stuck", 1)]
    assert "took longer than the timeout of 2 s; its worker was stopped" in report["errors"][("stuck", 0)]
    rows = keyed(CsvLog(out / "results.csv").rows())
    assert rows == {k: v for k, v in reference.items() if k[1] < 2}
    assert _all_gone([pid for pid in _children(os.getpid()) if pid not in before])   # killed workers too
    with pytest.raises(ValueError, match=r"Sweep: timeout = 0: must be a finite real number > 0 or None"):
        Sweep(SweepSpec.from_dict(data), tmp_path / "t", timeout=0)
    with pytest.raises(ValueError, match="Sweep: workers = 10000: this machine has"):
        Sweep(SweepSpec.from_dict(data), tmp_path / "u", workers=10000)
    assert not (tmp_path / "t").exists() and not (tmp_path / "u").exists()


def test_summary_and_plots_written_and_on_demand_for_partial_sweep(tmp_path, reference):
    out = tmp_path / "s"
    Sweep(SweepSpec.from_dict(spec_dict()), out, workers=2, progress=False).run()
    text = (out / "summary.md").read_text()
    assert "12 of 12 runs finished" in text and "| up |" in text and "| 4 |" in text
    assert (out / "plots" / "returns.png").stat().st_size > 0
    # partial: keep only the first 5 rows and summarise on demand
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:6]))
    assert "5 of 12 runs finished" in summarize(out)
    mean_up = np.mean([reference[("up", s)]["final"] for s in range(4)])
    assert f"{mean_up:.3g}" in text


# --------------------------------------------------------------------------- Ray

@pytest.mark.slow
def test_ray_backend_gives_the_same_numbers_as_local(tmp_path, reference):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(ROOT)}})
    try:
        out = tmp_path / "ray"
        report = Sweep(SweepSpec.from_dict(spec_dict()), out, backend="ray", progress=False).run()
    finally:
        ray.shutdown()
    assert report["finished"] == 12 and not report["failed"]
    assert keyed(CsvLog(out / "results.csv").rows()) == reference


def test_worker_on_a_node_without_the_sweep_folder_ships_files_back(tmp_path):
    from skillworks.sweep.tasks import Task, execute

    out = tmp_path / "s"
    sweep = Sweep(SweepSpec.from_dict(spec_dict(seeds=1)), out, workers=1, progress=False)
    sweep.run()
    task = Task("tests.test_sweep:run", "up", 0, {"seed": 0, "episodes": 6, "mode": "up"}, str(out), "another-id", 1)
    reply = execute(task)
    assert reply["ok"] and sorted(reply["files"]) == ["config.json", "metrics.csv", "result.json"]
    assert not (out / "runs" / "up" / "seed_0.partial").exists()
    assert json.loads(reply["files"]["result.json"])["scalars"] == {
        k: v for k, v in CsvLog(out / "results.csv").rows()[0].items() if k in ("final", "mean")}


def test_real_hallway_suite_runs_and_matches_direct_calls(tmp_path):
    from skillworks.experiments.ablations import hallway, suite
    from skillworks.tasks.hallway.experiment import HallwayConfig

    data = suite("hallway-options", seeds=2).to_dict()
    data["base"] = {**data["base"], "episodes": 15}
    data["variants"] = {k: data["variants"][k] for k in ("A", "H-deterministic")}
    out = tmp_path / "hallway"
    report = Sweep(SweepSpec.from_dict(data), out, workers=2, progress=False).run()
    assert report["finished"] == 4 and not report["failed"]
    rows = keyed(CsvLog(out / "results.csv").rows())
    direct = hallway(HallwayConfig(seeds=1, workers=1, planning=False, goals=("G1", "G2"), episodes=15,
                                   option_sets=("H",), slip=0.0, seed=1), tmp_path / "direct")
    assert rows[("H-deterministic", 1)]["final_steps_G2"] == direct["final_steps_G2"]
    saved = json.loads((out / "runs" / "H-deterministic" / "seed_1" / "result.json").read_text())
    assert saved["curves"]["steps_G1"] == direct["steps_G1"].tolist()
    assert (out / "plots" / "steps_G1.png").exists() and "| H-deterministic |" in (out / "summary.md").read_text()


def test_sweep_without_a_shared_folder_gives_the_same_results(tmp_path, reference, monkeypatch):
    import skillworks.sweep.tasks as tasks_module

    monkeypatch.setattr(tasks_module, "_same_sweep", lambda *a: False)   # forked workers inherit it
    out = tmp_path / "s"
    Sweep(SweepSpec.from_dict(spec_dict()), out, workers=2, progress=False).run()
    assert keyed(CsvLog(out / "results.csv").rows()) == reference
    assert sorted(p.name for p in (out / "runs" / "down" / "seed_3").iterdir()) == [
        "config.json", "metrics.csv", "result.json"]


def test_exact_policy_values_match_iterative_evaluation_of_the_primitive_mdp():
    from skillworks.experiments.ablations import exact_policy_values
    from options.models import TabularMDP, option_models, primitive_options
    from worlds.grid import GridWorld

    env = GridWorld(slip=1 / 3)
    mdp = TabularMDP.from_env(env)
    v = exact_policy_values(option_models(mdp, primitive_options(env.n_cells, 4), 0.9), mdp.terminal)
    # independent truth: V ← mean_a [R + γ P V] on the primitive model, V(goal) = 0
    w = np.zeros(env.n_cells)
    for _ in range(2000):
        w = (mdp.R + 0.9 * mdp.P @ w).mean(axis=1)
        w[mdp.terminal] = 0.0
    np.testing.assert_allclose(v, w, atol=1e-10)


def test_estimator_suite_is_reproducible_and_learns(tmp_path):
    from skillworks.experiments.ablations import PredictionConfig, prediction, suite

    cfg = PredictionConfig(estimator="td-lambda", option_set="A+H", episodes=30, seed=2)
    a, b = prediction(cfg), prediction(cfg, run_dir=tmp_path / "r")
    assert a["rms_error"].tolist() == b["rms_error"].tolist()
    assert a["rms_error"][-1] < a["rms_error"][0]
    assert [r["rms_error"] for r in CsvLog(tmp_path / "r" / "metrics.csv").rows()] == a["rms_error"].tolist()
    configs = suite("hallway-estimators", seeds=2).configs()   # every variant validates
    assert {c.estimator for c in configs.values()} == {"mc", "td0", "n-step", "td-lambda"}


def test_worker_process_that_dies_is_recorded_and_the_pool_restarts(tmp_path, reference):
    data = spec_dict(retries=1)
    data["variants"]["crash"] = {"fail": "exit"}
    out = tmp_path / "s"
    report = Sweep(SweepSpec.from_dict(data), out, workers=2, progress=False).run()
    assert ("crash", 1) in report["failed"]
    assert "worker process died" in report["errors"][("crash", 1)]
    rows = keyed(CsvLog(out / "results.csv").rows())
    assert {k: v for k, v in rows.items() if k[0] != "crash"} == reference   # the others all finished
    assert sorted(k for k in rows if k[0] == "crash") == [("crash", 0), ("crash", 2), ("crash", 3)]
    # each run has its own process, so only the run that died is charged
    assert [(r["variant"], r["seed"], r["attempt"]) for r in CsvLog(out / "failures.csv").rows()] == [
        ("crash", 1, 1), ("crash", 1, 2)]
    assert all(r["attempts"] == 1 for r in CsvLog(out / "results.csv").rows())


@pytest.mark.slow
def test_kitchen_suite_runs_and_matches_a_direct_call(tmp_path):
    from skillworks.experiments.ablations import kitchen, suite
    from skillworks.tasks.kitchen.experiment import KitchenConfig

    tiny = {"episodes": 4, "eval_every": 2, "eval_episodes": 2, "heldout_starts": 2, "max_episode_steps": 100}
    data = suite("kitchen-skills", seeds=1).to_dict()
    data["base"] = {**data["base"], **tiny}
    out = tmp_path / "kitchen"
    report = Sweep(SweepSpec.from_dict(data), out, workers=2, progress=False).run()
    assert report["finished"] == 2 and not report["failed"]
    direct = kitchen(KitchenConfig(mode="push", seeds=1, gif=False, seed=0, **tiny), tmp_path / "direct")
    row = keyed(CsvLog(out / "results.csv").rows())[("push", 0)]
    assert row["cleared_final"] == direct["cleared_final"] and row["learn_steps"] == direct["learn_steps"]
    saved = json.loads((out / "runs" / "push" / "seed_0" / "result.json").read_text())
    assert saved["curves"]["eval_steps"] == direct["eval_steps"].tolist()


# --------------------------------------------------------------------------- keywords, names, folders

def test_keywords_go_only_to_functions_with_a_parameter_of_that_name():
    from skillworks.sweep.tasks import keywords

    def plain(config, run_dir): ...
    def both(config, run_dir, progress=True, *, tensorboard=True): ...
    def positional(config, run_dir, tensorboard, /): ...
    def catch_all(config, run_dir, **kwargs): ...
    given = {"progress": False, "tensorboard": False}
    assert keywords(plain, **given) == {} and keywords(both, **given) == given
    assert keywords(positional, **given) == {} and keywords(catch_all, **given) == {}
    assert keywords(run, **given) == {"progress": False}


@pytest.mark.parametrize("tensorboard", [True, False])
def test_the_sweeps_tensorboard_choice_reaches_cells_that_take_it(tmp_path, tensorboard):
    data = spec_dict(example="tests.test_sweep:run_keywords", seeds=1)
    Sweep(SweepSpec.from_dict(data), tmp_path / "k", workers=1, progress=False, tensorboard=tensorboard).run()
    assert [r["tensorboard"] for r in CsvLog(tmp_path / "k" / "results.csv").rows()] == [tensorboard] * 3
    # a function without the keyword runs either way
    report = Sweep(SweepSpec.from_dict(spec_dict(seeds=1)), tmp_path / "p", workers=1, progress=False,
                   tensorboard=tensorboard).run()
    assert report["finished"] == 3 and not report["failed"]
    with pytest.raises(TypeError, match="tensorboard must be a bool, got str 'no'"):
        Sweep(SweepSpec.from_dict(data), tmp_path / "x", tensorboard="no")


def test_default_folder_of_a_named_sweep_carries_its_name(tmp_path, monkeypatch, capsys):
    from skillworks import cli

    monkeypatch.chdir(tmp_path)
    spec = tmp_path / "mine.json"
    spec.write_text(json.dumps(spec_dict(seeds=1, name="mine")))
    assert cli.main(["ablate", str(spec), "--workers", "1", "--quiet"]) == 0
    folders = [p.name for p in (tmp_path / "runs").iterdir()]
    assert len(folders) == 1 and folders[0].startswith("ablate-mine-"), folders
    assert json.loads((tmp_path / "runs" / folders[0] / "config.json").read_text())["name"] == "mine"


def test_print_names_the_copy_afresh_and_a_file_may_not_take_a_suites_name(tmp_path, capsys):
    import tomllib

    from skillworks import cli
    from skillworks.experiments.ablations import SUITES, copy_name, suite

    for name in SUITES:
        assert cli.main(["ablate", name, "--print"]) == 0
        text = capsys.readouterr().out
        data = tomllib.loads(text)
        assert data["name"] == copy_name(name) == f"my-{name}" and data["name"] not in SUITES
        assert text.startswith("# sweep file generated from the built-in suite")
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        assert load_spec(path).to_dict() == {**suite(name).to_dict(), "name": f"my-{name}"}
    clash = tmp_path / "clash.toml"
    clash.write_text((tmp_path / "hallway-options.toml").read_text().replace('"my-hallway-options"',
                                                                             '"hallway-options"'))
    assert cli.main(["ablate", str(clash), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "name 'hallway-options' is the built-in suite's" in err and "name = 'my-hallway-options'" in err
    assert not (tmp_path / "o").exists()
    # a sweep file is printed as it is: its own name, no header
    mine = tmp_path / "mine.json"
    mine.write_text(json.dumps(spec_dict(seeds=2, name="mine")))
    assert cli.main(["ablate", str(mine), "--print"]) == 0
    assert tomllib.loads(capsys.readouterr().out) == {**spec_dict(seeds=2, name="mine"), "seed_field": "seed",
                                                      "retries": 2}


def test_a_registered_function_from_no_importable_module_is_a_config_error(monkeypatch):
    from skillworks.registry import Experiment
    from skillworks.sweep import spec as spec_module

    def run(config, run_dir=None):
        return {}

    run.__module__ = None                                  # as for a function defined in an exec'd block
    monkeypatch.setitem(spec_module.EXPERIMENTS, "from-a-doc-block", Experiment(run))
    with pytest.raises(SweepConfigError, match="not defined in an importable module"):
        resolve_example("from-a-doc-block")
