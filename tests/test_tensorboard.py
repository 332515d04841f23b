"""TensorBoard in every run folder: the scalars of a run equal its metrics.csv rows."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from skillworks.runs import TENSORBOARD_MISSING, CsvLog, RunFolder, tensorboard_scalars

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

from skillworks.tasks.hallway import experiment as hallway
from skillworks.tasks.hallway.experiment import HallwayConfig  # noqa: E402

TINY_HALLWAY = dict(seeds=1, episodes=5, planning=False, plots=False, workers=1)


def events(folder: Path) -> list[Path]:
    return sorted(folder.glob("events.out.tfevents.*"))


def scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    """``{tag: [(step, value), ...]}`` of every event file in ``folder``."""
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def expected(rows: list[dict]) -> dict[str, list[tuple[int, float]]]:
    """What the tag rule makes of CSV rows (values as float32, as TensorBoard stores them)."""
    out: dict[str, list[tuple[int, float]]] = {}
    for i, row in enumerate(rows):
        step, values = tensorboard_scalars(row, i)
        for tag, value in values.items():
            out.setdefault(tag, []).append((step, float(np.float32(value))))
    return out


def assert_events_match_csv(folder: Path) -> None:
    assert events(folder), f"no event file in {folder}"
    rows = CsvLog(folder / "metrics.csv").rows()
    assert rows
    got = scalars(folder)
    assert got == expected(rows)


def test_tag_rule():
    step, values = tensorboard_scalars({"goal": "G1", "options": "H", "seed": 0, "episode": 3, "steps": 17}, 9)
    assert (step, values) == (3, {"goal=G1/options=H/seed=0/steps": 17.0})
    step, values = tensorboard_scalars({"seed": 2, "step": 400, "rms_error": 0.5, "ok": True}, 9)
    assert (step, values) == (400, {"seed=2/rms_error": 0.5, "seed=2/ok": 1.0})
    assert tensorboard_scalars({"x": 1.5}, 4) == (4, {"x": 1.5})


def test_hallway_run_writes_events_equal_to_the_csv(tmp_path):
    out = tmp_path / "r"
    hallway.run(HallwayConfig(**TINY_HALLWAY), out, progress=False)
    rows = CsvLog(out / "metrics.csv").rows()
    got = scalars(out)
    assert len(got) == len({(r["goal"], r["options"], r["seed"]) for r in rows})
    for r in rows:
        assert (r["episode"], float(r["steps"])) in got[f"goal={r['goal']}/options={r['options']}/seed={r['seed']}/steps"]
    assert sum(len(v) for v in got.values()) == len(rows)
    assert_events_match_csv(out)
    assert not (out / RunFolder.LOG).exists()


def test_resumed_run_appends_a_new_event_file(tmp_path):
    out = tmp_path / "r"
    hallway.run(HallwayConfig(**TINY_HALLWAY, goals=("G1",)), out, progress=False)
    first = events(out)
    hallway.run(HallwayConfig(**TINY_HALLWAY, goals=("G1",)), out, progress=False)  # nothing left to run
    assert len(events(out)) == len(first) + 1 and set(first) <= set(events(out))
    assert_events_match_csv(out)


def test_tensorboard_false_writes_none(tmp_path):
    hallway.run(HallwayConfig(**TINY_HALLWAY), tmp_path / "r", progress=False, tensorboard=False)
    assert not events(tmp_path / "r") and (tmp_path / "r" / "metrics.csv").exists()


def test_no_tensorboard_flag_writes_none(tmp_path, capsys):
    argv = ["--seeds", "1", "--episodes", "5", "--no-planning", "--no-plots", "--workers", "1", "--quiet"]
    assert hallway.main(argv + ["--out", str(tmp_path / "off"), "--no-tensorboard"]) == 0
    assert not events(tmp_path / "off") and (tmp_path / "off" / "metrics.csv").exists()
    assert hallway.main(argv + ["--out", str(tmp_path / "on")]) == 0
    assert events(tmp_path / "on")
    assert "tensorboard --logdir" in capsys.readouterr().out


def test_help_lists_no_tensorboard(capsys):
    with pytest.raises(SystemExit):
        hallway.main(["--help"])
    text = capsys.readouterr().out
    assert "--no-tensorboard" in text and "tensorboard package" in " ".join(text.split())


def test_without_tensorboard_the_run_succeeds_and_says_so_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # import fails
    out = tmp_path / "r"
    summary = hallway.run(HallwayConfig(**TINY_HALLWAY), out, progress=False)
    assert summary["G1"] and not events(out)
    config = HallwayConfig(**TINY_HALLWAY)
    assert len(CsvLog(out / "metrics.csv").rows()) == len(config.goals) * len(config.option_sets) * 5
    assert (out / RunFolder.LOG).read_text().splitlines() == [TENSORBOARD_MISSING]
    hallway.run(HallwayConfig(**TINY_HALLWAY), out, progress=False)  # resumed: still said once
    assert (out / RunFolder.LOG).read_text().splitlines() == [TENSORBOARD_MISSING]
    argv = ["--seeds", "1", "--episodes", "5", "--no-planning", "--no-plots", "--workers", "1", "--quiet"]
    assert hallway.main(argv + ["--out", str(tmp_path / "cli")]) == 0
    assert TENSORBOARD_MISSING in capsys.readouterr().out
    with RunFolder(tmp_path / "direct", {}) as folder:
        assert not folder.tensorboard and folder.tensorboard_note == TENSORBOARD_MISSING
        folder.log(episode=0, x=1.0)


def test_workers_rows_are_written_by_the_parent(tmp_path):
    out = tmp_path / "r"
    hallway.run(HallwayConfig(**{**TINY_HALLWAY, "workers": 2, "seeds": 2}), out, progress=False)
    assert len(events(out)) == 1  # one writer: the parent
    assert_events_match_csv(out)


# --------------------------------------------------------------------------- the other experiments

def test_option_learning_writes_events(tmp_path):
    from skillworks.experiments.option_learning import OptionLearningConfig, run

    run(OptionLearningConfig(seeds=1, intra_steps=400, eval_every=200, episodes=3, max_steps=2000),
        tmp_path / "r", progress=False)
    for part in ("intra", "discovery"):
        assert_events_match_csv(tmp_path / "r" / part)
    assert any(step == 400 for v in scalars(tmp_path / "r" / "intra").values() for step, _ in v)  # step column


def test_option_critic_writes_events(tmp_path):
    from skillworks.experiments.option_critic import TransferConfig, run

    run(TransferConfig(variants=("SARSA(0)",), seeds=1, episodes=100, max_steps=50, smooth=1),
        tmp_path / "r", progress=False)
    assert_events_match_csv(tmp_path / "r")


def test_continuous_hallway_writes_events(tmp_path):
    from skillworks.tasks.hallway.continuous import ContinuousConfig, run

    run(ContinuousConfig(seeds=1, episodes=2, eval_episodes=1, learners=("smdp_q",), gif=False,
                         heldout_starts=2, max_episode_steps=100), tmp_path / "r", progress=False)
    assert_events_match_csv(tmp_path / "r")


def test_kitchen_writes_events(tmp_path):
    from skillworks.tasks.kitchen.experiment import KitchenConfig, run

    run(KitchenConfig(mode="push", seeds=1, gif=False, episodes=4, eval_every=2, eval_episodes=2,
                      heldout_starts=2, max_episode_steps=100), tmp_path / "r", progress=False)
    assert_events_match_csv(tmp_path / "r")


def test_ablation_cells_write_events(tmp_path):
    from skillworks.experiments.ablations import PredictionConfig, prediction
    from skillworks.experiments.ablations import hallway as hallway_cell

    prediction(PredictionConfig(episodes=3), tmp_path / "p")
    assert_events_match_csv(tmp_path / "p")
    hallway_cell(HallwayConfig(**TINY_HALLWAY), tmp_path / "h")
    assert_events_match_csv(tmp_path / "h")
    prediction(PredictionConfig(episodes=3), tmp_path / "off", tensorboard=False)
    assert not events(tmp_path / "off")


def test_ablation_sweep_cells_write_events(tmp_path):
    from skillworks.experiments.ablations import suite
    from skillworks.sweep import Sweep, SweepSpec

    data = suite("hallway-estimators", seeds=1).to_dict()
    data["base"] = {**data.get("base", {}), "episodes": 3}
    report = Sweep(SweepSpec.from_dict(data), tmp_path / "s", workers=1, progress=False).run()
    assert report["finished"] and not report["failed"]
    cells = [p.parent for p in (tmp_path / "s" / "runs").rglob("metrics.csv")]
    assert cells
    for cell in cells:
        assert_events_match_csv(cell)
    assert not events(tmp_path / "s")  # the sweep's own folder logs no rows


def test_course_passes_tensorboard_to_its_folder(tmp_path, monkeypatch):
    """The course's tasks have fixed budgets (minutes), so ``_task`` is replaced by a stub: this checks the
    wiring only. The course logs no metrics rows (its record is ``results.json``), so its event file
    holds no scalars."""
    from skillworks.experiments import course

    monkeypatch.setattr(course, "_task", lambda name, config, progress: {"x": [1.0]})
    course.run(course.CourseConfig(tasks=("qlearning",)), tmp_path / "on", progress=False)
    assert events(tmp_path / "on")
    course.run(course.CourseConfig(tasks=("qlearning",)), tmp_path / "off", progress=False, tensorboard=False)
    assert not events(tmp_path / "off")


def test_every_experiment_command_has_the_flag():
    import dataclasses

    from skillworks.commands import Command
    from skillworks.experiments import course, option_critic, option_learning
    from skillworks.tasks.hallway import continuous as hallway_continuous
    from skillworks.tasks.kitchen import experiment as kitchen

    commands = [hallway.HallwayCommand, hallway_continuous.ContinuousCommand, kitchen.KitchenCommand,
                option_critic.TransferCommand, option_learning.OptionLearningCommand, course.CourseCommand]
    for cls in commands:
        assert issubclass(cls, Command)
        field = {f.name: f for f in dataclasses.fields(cls)}["tensorboard"]
        assert field.default is True


def test_continuous_world_cli_no_tensorboard(tmp_path):
    argv = ["--world", "continuous", "--seeds", "1", "--episodes", "2", "--eval-episodes", "1", "--learners",
            "smdp_q", "--no-gif", "--heldout-starts", "2", "--max-episode-steps", "100", "--quiet"]
    assert hallway.main(argv + ["--out", str(tmp_path / "off"), "--no-tensorboard"]) == 0
    assert not events(tmp_path / "off") and (tmp_path / "off" / "metrics.csv").exists()
    assert hallway.main(argv + ["--out", str(tmp_path / "on")]) == 0
    assert_events_match_csv(tmp_path / "on")


# --------------------------------------------------------------------------- the commands themselves

def all_events(folder: Path) -> list[Path]:
    return sorted(folder.rglob("events.out.tfevents.*"))


def assert_has_scalars(folder: Path) -> None:
    """``folder`` holds an event file, read back with at least one scalar event."""
    assert events(folder), f"no event file in {folder}"
    got = scalars(folder)
    assert got and all(got.values()), f"no scalars in the events of {folder}"


def test_skillworks_hallway_run_folder_holds_scalars_and_no_tensorboard_none(tmp_path, capsys):
    from skillworks import cli

    argv = ["hallway", "--seeds", "1", "--episodes", "3", "--goals", "G1", "--no-planning", "--no-plots",
            "--workers", "1", "--quiet"]
    assert cli.main(argv + ["--out", str(tmp_path / "on")]) == 0
    assert_has_scalars(tmp_path / "on")
    assert_events_match_csv(tmp_path / "on")
    assert cli.main(argv + ["--out", str(tmp_path / "off"), "--no-tensorboard"]) == 0
    assert (tmp_path / "off" / "metrics.csv").exists() and not all_events(tmp_path / "off")


def test_skillworks_kitchen_run_folder_holds_scalars_and_no_tensorboard_none(tmp_path, capsys):
    from skillworks import cli

    argv = ["kitchen", "--mode", "push", "--seeds", "1", "--no-gif", "--episodes", "2", "--eval-every", "2",
            "--eval-episodes", "1", "--heldout-starts", "1", "--max-episode-steps", "60", "--quiet"]
    assert cli.main(argv + ["--out", str(tmp_path / "on")]) == 0
    assert_has_scalars(tmp_path / "on")
    assert_events_match_csv(tmp_path / "on")
    assert cli.main(argv + ["--out", str(tmp_path / "off"), "--no-tensorboard"]) == 0
    assert (tmp_path / "off" / "metrics.csv").exists() and not all_events(tmp_path / "off")


def test_skillworks_ablate_cells_hold_scalars_and_no_tensorboard_none(tmp_path, capsys):
    """The walk a user takes: ``--print`` a suite to a file, edit it (fewer episodes), run it."""
    import tomllib

    import tomli_w

    from skillworks import cli

    assert cli.main(["ablate", "hallway-estimators", "--print"]) == 0
    data = tomllib.loads(capsys.readouterr().out)
    data["base"]["episodes"] = 3
    data["variants"] = {k: data["variants"][k] for k in ("mc", "td0")}
    spec = tmp_path / "my.toml"
    spec.write_text(tomli_w.dumps(data), encoding="utf-8")
    argv = ["ablate", str(spec), "--seeds", "1", "--workers", "1", "--quiet"]
    assert cli.main(argv + ["--out", str(tmp_path / "on")]) == 0
    cells = sorted(p.parent for p in (tmp_path / "on" / "runs").rglob("metrics.csv"))
    assert [c.relative_to(tmp_path / "on" / "runs").as_posix() for c in cells] == ["mc/seed_0", "td0/seed_0"]
    for cell in cells:
        assert_has_scalars(cell)
        assert_events_match_csv(cell)
    assert not events(tmp_path / "on")              # the sweep's own folder logs no rows
    assert cli.main(argv + ["--out", str(tmp_path / "off"), "--no-tensorboard"]) == 0
    assert len(list((tmp_path / "off" / "runs").rglob("metrics.csv"))) == 2
    assert not all_events(tmp_path / "off")
