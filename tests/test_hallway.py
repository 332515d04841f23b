"""The hallway experiment: run folder contents, resume, reproducibility across processes."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skillworks.tasks.hallway.experiment import HallwayConfig, learning_run, planning, run

ROOT = Path(__file__).resolve().parents[1]


def small(**kw):
    base = dict(seeds=2, episodes=15, workers=1, planning=False)
    return HallwayConfig(**(base | kw))


def test_run_folder_contents_and_resume(tmp_path):
    config = small(goals=("G1",), option_sets=("A", "H"))
    summary = run(config, tmp_path / "run", progress=False)
    run_dir = Path(summary["run_dir"])
    for name in ("config.json", "metrics.csv", "learning_G1.png", "summary.md"):
        assert (run_dir / name).exists(), name
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    assert len(rows) == 2 * 2 * 15
    before = (run_dir / "metrics.csv").read_bytes()
    run(config, run_dir, progress=False)  # everything is done: resuming adds nothing
    assert (run_dir / "metrics.csv").read_bytes() == before


def test_planning_rows_reproduce_the_paper():
    rows = {(r["slip"], r["goal"], r["options"]): r for r in planning(HallwayConfig(goals=("G1",)))}
    assert rows[0.0, "G1", "H"]["sweeps_to_exact"] == 2
    assert rows[0.0, "G1", "A"]["sweeps_to_exact"] > 10
    stochastic = [k for k in rows if k[0] > 0]
    assert rows[stochastic[0][0], "G1", "H"]["sweeps_to_1pct"] < rows[stochastic[0][0], "G1", "A"]["sweeps_to_1pct"]


def test_options_help_from_the_first_episode():
    """Sutton, Precup & Singh (1999): with hallway options the first episodes are much shorter."""
    config = HallwayConfig(episodes=1)
    first = {o: np.array([learning_run(config, "G1", o, s)[0] for s in range(40)]) for o in ("A", "H", "A+H")}
    assert first["H"].mean() < 0.6 * first["A"].mean()
    assert first["A+H"].mean() < 0.8 * first["A"].mean()


def test_bad_config_is_refused_before_running():
    with pytest.raises(ValueError, match="unknown goal 'G3'"):
        HallwayConfig(goals=("G3",))
    with pytest.raises(ValueError, match="unknown option set"):
        HallwayConfig(option_sets=("B",))


@pytest.mark.slow
def test_same_seed_same_curves_in_fresh_processes_any_hashseed(tmp_path):
    code = ("import sys; from skillworks.tasks.hallway.experiment import HallwayConfig, run; "
            "run(HallwayConfig(seeds=2, episodes=10, workers=2, planning=False), sys.argv[1], progress=False)")
    outputs = []
    for i, hashseed in enumerate(("0", "4242")):
        env = dict(os.environ, PYTHONHASHSEED=hashseed)
        subprocess.run([sys.executable, "-c", code, str(tmp_path / f"r{i}")], check=True, env=env, cwd=ROOT)
        outputs.append((tmp_path / f"r{i}" / "metrics.csv").read_bytes())
    assert outputs[0] == outputs[1]


def test_learner_choice_runs_each_high_level_learner():
    config = small(goals=("G1",), learner="sarsa")
    assert learning_run(config, "G1", "A+H", 0).shape == (15,)
    config = small(goals=("G1",), learner="policy-gradient")
    assert learning_run(config, "G1", "H", 0).shape == (15,)
    with pytest.raises(ValueError, match="unknown learner 'dqn'"):
        HallwayConfig(learner="dqn")


def test_curves_are_bit_identical_to_those_recorded_before_the_learner_protocol():
    """Steps per episode of every (learner, goal, option set, seed) in ``tests/data/hallway_curves.json``,
    recorded from the learners' own episode loops before one SMDP loop served them all."""
    import json

    recorded = json.loads((Path(__file__).parent / "data" / "hallway_curves.json").read_text())["curves"]
    assert len(recorded) == 28
    for key, steps in recorded.items():
        learner, goal, option_set, seed = key.split("|")
        config = HallwayConfig(learner=learner, episodes=len(steps))
        assert learning_run(config, goal, option_set, int(seed)).tolist() == steps, key
