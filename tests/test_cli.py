"""The ``skillworks`` command: help, delegation, one-line usage errors, --version, bench, render, ablate."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from skillworks import bench, cli
from skillworks.commands import tyro_message
from skillworks.runs import CsvLog

ROOT = Path(__file__).resolve().parent.parent


def _skillworks(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The command in a fresh process, as the console script runs it (``skillworks.cli:main``)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "skillworks.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True)


def test_top_level_help_lists_every_command(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("hallway", "kitchen", "option-learning", "course", "ablate", "bench", "render"):
        assert re.search(rf"\n    {name}\s", out), name
    assert "skillworks COMMAND --help" in out
    assert cli.main([]) == 2                                   # no command: help, non-zero


def test_console_script_entry_point(tmp_path):
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["skillworks"] == "skillworks.cli:main"
    out = _skillworks("--help", cwd=tmp_path)
    assert out.returncode == 0 and "commands:" in out.stdout


def test_version_is_the_installed_distributions_which_is_pyprojects(tmp_path):
    import skillworks

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert skillworks.__version__ == metadata.version("skillworks") == declared
    out = subprocess.run([sys.executable, "-c", "import skillworks; print(skillworks.__version__)"], cwd=tmp_path,
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == declared


def test_version_everywhere(capsys):
    expected = f"skillworks {metadata.version('skillworks')}"
    for argv in (["--version"], ["hallway", "--version"], ["ablate", "--version"], ["bench", "--version"],
                 ["render", "--version"]):
        assert cli.main(argv) == 0
        assert capsys.readouterr().out.strip() == expected


def test_unknown_command_suggests_the_close_one(capsys):
    assert cli.main(["hallwy"]) == 2
    assert "did you mean 'hallway'" in capsys.readouterr().err


def test_missing_command_module_gives_a_clear_message(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "kitchen", ("skillworks.experiments.kitchen_not_written_xyz", "kitchen"))
    assert cli.main(["kitchen"]) == 2
    err = capsys.readouterr().err
    assert "skillworks kitchen: error: skillworks.experiments.kitchen_not_written_xyz is not in this installation" in err


def test_import_error_inside_a_command_is_not_hidden(tmp_path, monkeypatch):
    (tmp_path / "broken_example_xyz.py").write_text("import no_such_dependency_xyz\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(cli.COMMANDS, "kitchen", ("broken_example_xyz", "kitchen"))
    with pytest.raises(ModuleNotFoundError, match="no_such_dependency_xyz"):
        cli.main(["kitchen"])


def test_subcommand_delegates_argv_to_the_module_main(monkeypatch):
    import skillworks.tasks.hallway.experiment as hallway

    seen = {}

    def fake_main(argv):
        seen["argv"] = argv
        return 0

    monkeypatch.setattr(hallway, "main", fake_main)
    assert cli.main(["hallway", "--seeds", "3", "--quiet"]) == 0
    assert seen == {"argv": ["--seeds", "3", "--quiet"]}


@pytest.mark.parametrize("command", list(cli.COMMANDS))
def test_every_subcommand_help_reads_as_skillworks(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main([command, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: skillworks {command}")
    if command not in ("bench", "render", "ablate"):
        assert "--out" in out and "--quiet" in out and "--seed" in out


def test_config_fields_have_help_text(capsys):
    with pytest.raises(SystemExit):
        cli.main(["hallway", "--help"])
    out = capsys.readouterr().out
    assert "Probability that another move replaces the intended one." in out   # HallwayConfig.slip's docstring
    assert "--no-planning" in out and "--options" in out


def test_continuous_world_has_its_own_flags(capsys):
    with pytest.raises(SystemExit):
        cli.main(["hallway", "--world", "continuous", "--help"])
    out = capsys.readouterr().out
    assert "--skills {dmp,stable_linear}" in out and "--skills-from" in out and "--train" in out


# --------------------------------------------------------------------------- usage errors

@pytest.mark.parametrize("args, message", [
    (["hallway", "--episodes", "-5"], "HallwayConfig: episodes = -5: must be an integer ≥ 1"),
    (["hallway", "--slip", "2"], "HallwayConfig: slip = 2.0: must be a finite real number in [0, 1]"),
    (["hallway", "--slip", "nan"], "HallwayConfig: slip = nan: must be a finite real number in [0, 1]"),
    (["hallway", "--goals", "G1", "G1"], "HallwayConfig: goals = ('G1', 'G1'): names 'G1' twice"),
    (["hallway", "--workers", "10000"], "HallwayConfig: workers = 10000: this machine has"),
    (["hallway", "--out", ""], "--out is empty"),
    (["hallway", "--out=", "--seeds", "2"], "--out is empty"),
    (["hallway", "--out", "afile"], "--out = 'afile': 'afile' is a file, not a folder"),
    (["hallway", "--out", "afile/run"], "--out = 'afile/run': 'afile' is a file, not a folder"),
    (["hallway", "--world", "continuous", "--skills-from", "missing"],
     "ContinuousConfig: skills_from = 'missing': no such folder"),
    (["kitchen", "--skills-from", "afile"], "KitchenConfig: skills_from = 'afile': is a file, not a folder"),
    (["hallway", "--episodes", "x"], "--episodes: invalid literal for int()"),
    (["hallway", "--options", "B"], "invalid choice 'B' for argument '--options'"),
    (["hallway", "--epsiodes", "3"], "Unrecognized options: --epsiodes, 3 (did you mean --episodes?)"),
    (["hallway", "--world", "continuous", "--episodes", "0"], "ContinuousConfig: episodes = 0: must be an integer ≥ 1"),
    (["kitchen", "--mode", "fly"], "invalid choice 'fly' for argument '--mode'"),
    (["kitchen", "--n-blocks", "0"], "KitchenConfig: n_blocks = 0: must be an integer ≥ 1"),
    (["option-learning", "--slip", "-1"], "slip = -1.0: must be a finite real number in [0, 1]"),
    (["ablate", "hallway-options", "--workers", "0"], "ablate: workers = 0: must be an integer ≥ 1"),
    (["ablate", "hallway-options", "--workers", "10000"], "ablate: workers = 10000: this machine has"),
    (["ablate", "hallway-options", "--timeout", "0"], "ablate: timeout = 0.0: must be a finite real number > 0"),
    (["render", "GridFourRooms", "--policy", "os:system"], "--policy os:system: system is not a policy factory"),
    (["render", "GridFourRooms", "--policy", "shutil:rmtree"], "--policy shutil:rmtree: rmtree is not a policy factory"),
    (["render", "GridFourRooms", "--out", "afile"], "--out = 'afile': 'afile' is a file, not a folder"),
    (["bench", "gridworld", "--out", "afile/x"], "--out = 'afile/x': 'afile' is a file, not a folder"),
    (["ablate", "hallway-options", "--out", "afile"], "--out = 'afile': 'afile' is a file, not a folder"),
    (["render", "GridFourRooms", "--max-steps", "0"], "--max-steps must be ≥ 1, got 0"),
])
def test_bad_values_are_one_line_usage_errors_and_write_nothing(args, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("not a folder")
    assert cli.main(args) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"skillworks {args[0]}: error: ") and message in err[0]
    assert captured.out == ""
    assert [p.name for p in tmp_path.iterdir()] == ["afile"]   # no run folder, nothing at all


def test_usage_error_in_a_fresh_process_has_no_traceback(tmp_path):
    for args, message in ((["hallway", "--episodes", "-5"], "episodes = -5: must be an integer ≥ 1"),
                          (["hallway", "--slip", "2"], "slip = 2.0: must be a finite real number in [0, 1]"),
                          (["hallway", "--workers", "10000"], "workers = 10000: this machine has")):
        out = _skillworks(*args, cwd=tmp_path)
        lines = out.stderr.splitlines()
        assert out.returncode == 2 and out.stdout == "" and len(lines) == 1
        assert lines[0].startswith("skillworks hallway: error: ") and message in lines[0]
        assert not (tmp_path / "runs").exists()


def test_tyro_message_reads_both_box_styles_plain_text_and_nothing():
    utf8 = ("╭─ Value error ────────────────╮\n│ Error parsing --episodes:    │\n│ invalid literal 'x'          │\n"
            "│ ──────────────────────────── │\n│ For full helptext, see …     │\n╰──────────────────────────────╯\n")
    ascii_ = (" Value error        \n ------------------ \n  Error parsing --episodes: \n  invalid literal 'x'\n"
              "  ------------------\n  For full helptext, see … \n                    \n")
    assert tyro_message(utf8) == tyro_message(ascii_) == "--episodes: invalid literal 'x'"
    unknown = (" Unrecognized options \n -------- \n  Unrecognized options: --epsiodes \n  --------\n"
               "  Perhaps you meant:\n      --episodes INT\n  --------\n")
    assert tyro_message(unknown) == "Unrecognized options: --epsiodes (did you mean --episodes?)"
    assert tyro_message(" Value error \n ----- \n  Error parsing RenderArgs: --fps must be positive\n") == (
        "--fps must be positive")
    assert tyro_message("\x1b[31musage: bad thing\x1b[0m\n") == "usage: bad thing"
    assert tyro_message("") == "invalid command line"


def test_existing_folder_of_another_config_is_a_usage_error(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"something": "else"}))
    assert cli.main(["hallway", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different config" in err[0]
    assert sorted(p.name for p in out.iterdir()) == ["config.json"]


# --------------------------------------------------------------------------- bench

@pytest.fixture
def fake_checkout(tmp_path, monkeypatch):
    """A folder with benchmarks/ (a source checkout) as the current directory; the package's own checkout hidden."""
    folder = tmp_path / "checkout" / "benchmarks"
    folder.mkdir(parents=True)
    (folder / "__init__.py").write_text("")                            # a package, as the checkout's own
    (folder / "bench_alpha.py").write_text(
        '"""Alpha: what it measures."""\nimport json\nprint("alpha report")\n'
        'print(json.dumps({"figure": "alpha", "value": 1, "unit": "s", "peer": None, "peer_value": None, "ratio": None}))\n')
    (folder / "bench_broken.py").write_text("raise SystemExit(3)\n")
    monkeypatch.setattr(bench, "SOURCE_ROOT", tmp_path / "elsewhere")
    monkeypatch.chdir(folder.parent)
    return folder.parent


def test_bench_lists_and_runs_one(fake_checkout, tmp_path, capfd):
    assert cli.main(["bench", "--list"]) == 0
    out = capfd.readouterr().out
    assert "alpha                Alpha: what it measures." in out and "broken" in out
    assert cli.main(["bench", "bench_alpha.py", "--out", str(tmp_path / "b")]) == 0
    out = capfd.readouterr().out
    assert "alpha report" in out and '"figure": "alpha"' in out
    assert "alpha report" in (tmp_path / "b" / "alpha.log").read_text()
    assert json.loads((tmp_path / "b" / "figures.jsonl").read_text())["figure"] == "alpha"


def test_bench_finds_the_checkout_from_a_subfolder(fake_checkout, monkeypatch, capfd):
    (fake_checkout / "docs").mkdir()
    monkeypatch.chdir(fake_checkout / "docs")
    assert cli.main(["bench", "--list"]) == 0
    assert "alpha" in capfd.readouterr().out


def test_bench_reports_failures_and_unknown_names(fake_checkout, tmp_path, capfd):
    assert cli.main(["bench", "--out", str(tmp_path / "b"), "--quiet"]) == 1          # runs all; one fails
    captured = capfd.readouterr()
    assert "failed: broken" in captured.err and "alpha report" not in captured.out
    assert cli.main(["bench", "gamma"]) == 2
    assert "skillworks bench: error: unknown benchmark(s) ['gamma']" in capfd.readouterr().err


def test_bench_without_benchmarks_says_how_to_get_them(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench, "SOURCE_ROOT", tmp_path / "site-packages")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["bench"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ship with the source, not the wheel" in err[0] and "skillworks bench" in err[0]


def test_bench_finds_this_checkout():
    assert bench.find_benchmarks(Path("/")) == ROOT / "benchmarks"


# --------------------------------------------------------------------------- render

def test_render_writes_a_gif_of_the_episode(tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "ep"
    assert cli.main(["render", "GridFourRooms", "--out", str(out), "--max-steps", "12", "--seed", "1"]) == 0
    frames = iio.imread(out / "episode.gif", index=None)
    message = capsys.readouterr().out
    steps = int(message.split(": ")[1].split(" steps")[0])
    assert frames.shape[0] == steps + 1 and 1 <= steps <= 12
    again = tmp_path / "again"
    cli.main(["render", "worlds/GridFourRooms-v0", "--out", str(again), "--max-steps", "12", "--seed", "1", "--quiet"])
    assert capsys.readouterr().out == ""
    np.testing.assert_array_equal(iio.imread(again / "episode.gif", index=None), frames)   # seeded: same episode


def test_render_unknown_world(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["render", "FourRoom"]) == 2
    assert "skillworks render: error: unknown world 'FourRoom'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- ablate

def _spec(tmp_path, **patch) -> Path:
    data = {"example": "tests.test_sweep:run", "seeds": 2, "base": {"episodes": 3},
            "variants": {"up": {"mode": "up"}, "down": {"mode": "down"}}}
    data.update(patch)
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(data))
    return path


def test_ablate_runs_a_sweep_file_and_summarizes(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["ablate", str(_spec(tmp_path)), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert len(CsvLog(out / "results.csv").rows()) == 4
    assert "4 of 4 runs finished" in capsys.readouterr().out
    assert cli.main(["ablate", str(_spec(tmp_path)), "--out", str(out), "--summarize"]) == 0
    assert "| up |" in capsys.readouterr().out
    assert cli.main(["ablate", str(_spec(tmp_path)), "--summarize"]) == 2
    assert "--summarize reads a sweep folder" in capsys.readouterr().err


def test_ablate_seed_and_seeds_pick_the_seeds(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["ablate", str(_spec(tmp_path)), "--out", str(out), "--workers", "1", "--quiet",
                     "--seeds", "1", "--seed", "5"]) == 0
    assert sorted({r["seed"] for r in CsvLog(out / "results.csv").rows()}) == [5]


def test_ablate_bad_config_fails_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "out"
    spec = _spec(tmp_path, variants={"up": {"mood": "up"}})
    assert cli.main(["ablate", str(spec), "--out", str(out)]) == 2
    assert "unknown key 'mood'" in capsys.readouterr().err
    assert not out.exists()
    spec = _spec(tmp_path, variants={"up": {"episodes": "many"}})
    assert cli.main(["ablate", str(spec), "--out", str(out)]) == 2
    assert "expected an int, got str" in capsys.readouterr().err
    assert cli.main(["ablate", str(tmp_path / "missing.toml")]) == 2
    assert "no sweep file" in capsys.readouterr().err


def test_ablate_lists_and_prints_suites(tmp_path, capsys):
    from skillworks.experiments.ablations import SUITES, suite
    from skillworks.sweep import load_spec

    assert cli.main(["ablate", "--list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in SUITES)
    assert cli.main(["ablate", "hallway-options", "--print", "--seeds", "3"]) == 0
    path = tmp_path / "suite.toml"
    path.write_text(capsys.readouterr().out)
    assert load_spec(path).to_dict() == suite("hallway-options", seeds=3).to_dict() | {"name": "my-hallway-options"}


def test_render_calls_a_policy_factory_only_when_it_is_marked_as_one(tmp_path, monkeypatch, capsys):
    """``--policy MODULE:NAME`` imports the module but calls NAME only if ``@policy_factory`` marks it."""
    (tmp_path / "my_policies.py").write_text(
        "from skillworks.render import policy_factory\n"
        "CALLED = []\n"
        "def unmarked(env):\n    CALLED.append(env)\n    return lambda obs: 0\n"
        "@policy_factory\n"
        "def always_up(env):\n    CALLED.append(env)\n    return lambda obs: 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["render", "GridFourRooms", "--policy", "my_policies:unmarked", "--out", "a", "--quiet"]) == 2
    import my_policies

    assert my_policies.CALLED == [] and not (tmp_path / "a").exists()
    assert "unmarked is not a policy factory" in capsys.readouterr().err
    assert cli.main(["render", "GridFourRooms", "--policy", "my_policies:always_up", "--out", "b", "--quiet",
                     "--max-steps", "5"]) == 0
    assert len(my_policies.CALLED) == 1 and (tmp_path / "b" / "episode.gif").exists()
