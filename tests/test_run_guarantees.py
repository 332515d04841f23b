"""Run folders and sweeps under concurrency and odd names: one writer, identifiers as strings,
safe names, whole tables, only registered (or explicit module:function) experiments, seeds ≥ 0."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from skillworks import cli
from skillworks.runs import CsvLog, RunFolder, RunFolderLocked
from skillworks.sweep import Sweep, SweepConfigError, SweepSpec

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def spec_dict(**patch) -> dict:
    data = {"example": "tests.test_sweep:run", "seeds": 2, "base": {"episodes": 3},
            "variants": {"up": {"mode": "up"}, "down": {"mode": "down"}}}
    data.update(patch)
    return data


# --------------------------------------------------------------------------- 1. one writer per folder

def test_second_run_folder_is_refused_until_the_first_closes(tmp_path):
    first = RunFolder(tmp_path, {"a": 1}, tensorboard=False)
    first.log(episode=0, ret=1.0)
    with pytest.raises(RunFolderLocked, match="in use by another writer"):
        RunFolder(tmp_path, {"a": 1}, tensorboard=False)
    first.close()
    with RunFolder(tmp_path, {"a": 1}, tensorboard=False) as again:
        assert again.rows() == [{"episode": 0, "ret": 1.0}]


HOLDER = """
import sys, time
from skillworks.runs import RunFolder
folder = RunFolder(sys.argv[1], {"a": 1}, tensorboard=False)
print("held", flush=True)
time.sleep(600)
"""


def test_lock_is_held_across_processes_and_released_by_sigkill(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_path)], stdout=subprocess.PIPE, text=True,
                              env=ENV)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunFolderLocked):
            RunFolder(tmp_path, {"a": 1}, tensorboard=False)
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=60)
        RunFolder(tmp_path, {"a": 1}, tensorboard=False).close()  # the OS released it with the process
    finally:
        if holder.poll() is None:
            holder.kill()
            holder.wait()
        holder.stdout.close()


def test_second_sweep_into_a_running_sweeps_folder_exits_2_with_one_line(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(spec_dict(seeds=3, base={"episodes": 4, "delay": 0.25})))
    out = tmp_path / "out"
    first = subprocess.Popen([sys.executable, "-m", "skillworks.sweep", str(spec), "--out", str(out),
                              "--workers", "2", "--quiet"], cwd=ROOT, env=ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not (out / "runs").exists() and time.monotonic() < deadline:  # the first holds the lock by now
            time.sleep(0.05)
        assert first.poll() is None, "the first sweep ended before the second could start"
        assert cli.main(["ablate", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "in use by another writer" in err[0], err
        assert first.wait(timeout=120) == 0
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    text = (out / "results.csv").read_text().splitlines()
    assert len(text) == 1 + 6 and text.count(text[0]) == 1          # one header, one row per run
    assert "6 of 6 runs finished" in (out / "summary.md").read_text()


# --------------------------------------------------------------------------- 2. identifiers stay strings

def test_numeric_looking_variant_names_round_trip_and_do_not_rerun(tmp_path):
    variants = {"01": {"mode": "up"}, "1e5": {"mode": "down"}, "2.50": {}, "1": {}}
    out = tmp_path / "s"
    report = Sweep(SweepSpec.from_dict(spec_dict(variants=variants)), out, workers=1, progress=False).run()
    assert report["finished"] == 8 and not report["failed"]
    rows = CsvLog(out / "results.csv").rows()
    assert sorted({r["variant"] for r in rows}) == sorted(variants)
    assert all(isinstance(r["variant"], str) for r in rows)
    before = (out / "results.csv").read_bytes()
    again = Sweep(SweepSpec.from_dict(spec_dict(variants=variants)), out, workers=1, progress=False).run()
    assert again["finished"] == 8 and (out / "results.csv").read_bytes() == before   # nothing re-run
    assert "8 of 8 runs finished" in (out / "summary.md").read_text()


def test_csv_text_columns_are_not_parsed(tmp_path):
    log = CsvLog(tmp_path / "t.csv", text_columns=("name", "variant"))
    log.extend([{"name": "007", "variant": "1e5", "x": "2.50"}])
    assert log.rows() == [{"name": "007", "variant": "1e5", "x": 2.5}]


# --------------------------------------------------------------------------- 3. names

@pytest.mark.parametrize("name", ["a\n", "a\r", " a", "a ", "", "a b", "a/b", "..", "-a", "a\x00", "a\tb",
                                  "é", "x" * 65])
def test_unsafe_variant_names_are_refused(name):
    with pytest.raises(SweepConfigError, match=r"variant name .* is not allowed: use 1-64 characters"):
        SweepSpec.from_dict(spec_dict(variants={name: {}}))


def test_unsafe_sweep_name_is_refused():
    with pytest.raises(SweepConfigError, match="sweep name 'x\\\\n' is not allowed"):
        SweepSpec.from_dict(spec_dict(name="x\n"))


# --------------------------------------------------------------------------- 4. whole tables

def test_torn_planning_table_is_rewritten_whole_on_resume(tmp_path):
    from skillworks.tasks.hallway.experiment import HallwayConfig, run

    config = HallwayConfig(goals=("G1",), option_sets=("H",), seeds=1, episodes=2, workers=1, plots=False)
    run(config, tmp_path, progress=False)
    whole = (tmp_path / "planning.csv").read_bytes()
    lines = whole.splitlines(keepends=True)
    assert len(lines) == 1 + 6                                  # header + 2 slips × 1 goal × 3 option sets
    (tmp_path / "planning.csv").write_bytes(b"".join(lines[:3]) + lines[3][:5])   # a write cut short
    run(config, tmp_path, progress=False)
    assert (tmp_path / "planning.csv").read_bytes() == whole


def test_replace_is_all_or_nothing(tmp_path, monkeypatch):
    log = CsvLog(tmp_path / "t.csv")
    log.replace([{"a": 1}, {"a": 2}])
    monkeypatch.setattr(os, "replace", lambda *a: (_ for _ in ()).throw(OSError("killed before the rename")))
    with pytest.raises(OSError):
        log.replace([{"a": 3}, {"a": 4}, {"a": 5}])
    assert CsvLog(tmp_path / "t.csv").rows() == [{"a": 1}, {"a": 2}]


# --------------------------------------------------------------------------- 5. what runs from a sweep file

def test_unregistered_example_is_refused_before_any_import(tmp_path, capsys):
    sys.modules.pop("this", None)
    for example in ("this", "os.path", "tests.test_sweep", "a b:c", "x:y:z"):
        with pytest.raises(SweepConfigError, match=r"not allowed: name a registered experiment \(.*hallway"):
            SweepSpec.from_dict(spec_dict(example=example))
    assert "this" not in sys.modules and capsys.readouterr().out == ""
    spec = tmp_path / "spec.toml"
    spec.write_text('example = "this"\nseeds = 1\n[variants.a]\n')
    assert cli.main(["ablate", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert "this" not in sys.modules and not (tmp_path / "out").exists()


def test_registered_and_explicit_examples_resolve():
    from skillworks.tasks.hallway.experiment import HallwayConfig
    from skillworks.sweep.spec import EXPERIMENTS, register_experiment, resolve_example

    assert resolve_example("hallway")[1] is HallwayConfig
    from tests.test_sweep import FakeConfig, run

    register_experiment("fake-test", run)
    try:
        assert resolve_example("fake-test") == (run, FakeConfig)
    finally:
        EXPERIMENTS.pop("fake-test")


# --------------------------------------------------------------------------- 6. seeds

@pytest.mark.parametrize("seeds", [[-1], [0, -3], [2, -2**40]])
def test_negative_or_non_int_seeds_are_refused(seeds):
    with pytest.raises(SweepConfigError, match="a seed must be an int ≥ 0"):
        SweepSpec.from_dict(spec_dict(seeds=seeds))


def test_negative_seed_flags_and_config_seeds_are_refused(tmp_path, capsys):
    from skillworks.experiments.ablations import PredictionConfig
    from skillworks.experiments.course import CourseConfig
    from skillworks.tasks.hallway.experiment import HallwayConfig
    from skillworks.experiments.option_critic import TransferConfig

    for cls in (HallwayConfig, PredictionConfig, CourseConfig, TransferConfig):
        with pytest.raises(ValueError, match=f"{cls.__name__}: seed = -1: must be an integer ≥ 0"):
            cls(seed=-1)
    assert cli.main(["hallway", "--seed", "-1", "--out", str(tmp_path / "h")]) == 2
    assert "HallwayConfig: seed = -1: must be an integer ≥ 0" in capsys.readouterr().err and not (tmp_path / "h").exists()
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(spec_dict()))
    assert cli.main(["ablate", str(spec), "--seed", "-2", "--out", str(tmp_path / "o")]) == 2
    assert "a seed must be an int ≥ 0" in capsys.readouterr().err and not (tmp_path / "o").exists()
