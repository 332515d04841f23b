"""Run folders: config guard, exact round-trip of logged rows, SIGKILL-safe appends; plots and tables."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from skillworks.plots import mean_ci, plot_curves, summary_table
from skillworks.stats import interval, iqm
from skillworks.runs import CsvLog, RunFolder, RunFolderError

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Cfg:
    seed: int = 0
    alpha: float = 0.125
    sizes: tuple[int, ...] = (1, 2)


def test_config_written_and_same_config_reopens(tmp_path):
    folder = RunFolder(tmp_path / "r", Cfg(seed=3), tensorboard=False)
    assert json.loads((tmp_path / "r" / "config.json").read_text()) == {"seed": 3, "alpha": 0.125, "sizes": [1, 2]}
    folder.log(episode=0, ret=1.5)
    folder.close()                                          # one writer at a time: release, then reopen
    again = RunFolder(tmp_path / "r", {"seed": 3, "alpha": 0.125, "sizes": [1, 2]}, tensorboard=False)
    assert again.rows() == [{"episode": 0, "ret": 1.5}]


def test_other_config_is_refused_and_nothing_overwritten(tmp_path):
    RunFolder(tmp_path, Cfg(seed=3), tensorboard=False).log(episode=0, ret=1.0)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(RunFolderError, match=r"different config \(differs in \['alpha'\]\)"):
        RunFolder(tmp_path, Cfg(seed=3, alpha=0.5), tensorboard=False)
    assert before == {p.name: p.read_bytes() for p in tmp_path.iterdir()}


def test_rows_round_trip_exactly(tmp_path):
    folder = RunFolder(tmp_path, {}, tensorboard=False)
    values = np.random.default_rng(0).normal(size=50) / 3
    for i, v in enumerate(values):
        folder.log(episode=i, ret=float(v), variant="a,b \"q\"", done=bool(i % 2), steps=np.int64(i * 7),
                   loss=v, flag=np.bool_(i % 2))
    rows = folder.rows()
    assert [r["ret"] for r in rows] == values.tolist()        # bit-exact floats
    assert rows[3] == {"episode": 3, "ret": values[3], "variant": 'a,b "q"', "done": True, "steps": 21,
                       "loss": values[3], "flag": True}
    assert folder.done_keys("episode") == {(i,) for i in range(50)}


def test_row_keys_must_match_header(tmp_path):
    folder = RunFolder(tmp_path, {}, tensorboard=False)
    folder.log(episode=0, ret=1.0)
    with pytest.raises(RunFolderError, match=r"missing \['ret'\], unexpected \['return'\]"):
        folder.log(episode=1, **{"return": 2.0})
    with pytest.raises(RunFolderError, match="no column"):
        folder.done_keys("seed")
    assert len(folder.rows()) == 1


def test_torn_last_line_dropped_on_reopen_and_not_duplicated(tmp_path):
    folder = RunFolder(tmp_path, {}, tensorboard=False)
    for i in range(3):
        folder.log(episode=i, ret=i / 7)
    with open(tmp_path / "metrics.csv", "a") as f:
        f.write("3,0.4285")                                    # a write cut short by a kill
    assert len(folder.rows()) == 3                             # readers ignore the torn line
    folder.close()
    resumed = RunFolder(tmp_path, {}, tensorboard=False)
    start = len(resumed.done_keys("episode"))
    for i in range(start, 5):
        resumed.log(episode=i, ret=i / 7)
    assert resumed.rows() == [{"episode": i, "ret": i / 7} for i in range(5)]


def test_torn_header_leaves_an_empty_log(tmp_path):
    (tmp_path / "m.csv").write_text("epis")
    log = CsvLog(tmp_path / "m.csv")
    assert log.header is None and log.rows() == []
    log.append({"episode": 0})
    assert log.rows() == [{"episode": 0}]


_WRITER = """
import sys
from skillworks.runs import RunFolder
folder = RunFolder(sys.argv[1], {"n": 1}, tensorboard=False)
i = len(folder.rows())
while True:
    folder.log(episode=i, ret=i * 0.5, note="x" * 200)
    i += 1
"""


def _complete_rows(path) -> int:
    """Complete data lines of a CSV being written, read without touching it.

    (Opening a ``CsvLog`` repairs a torn last line, which must not happen while
    another process is still writing that line.)
    """
    return max(path.read_bytes().count(b"\n") - 1, 0) if path.exists() else 0


def test_sigkill_while_logging_loses_nothing_written(tmp_path):
    path = tmp_path / "run"
    metrics = path / "metrics.csv"
    for _ in range(2):                                        # kill, resume, kill again
        target = _complete_rows(metrics) + 50
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path)], cwd=ROOT,
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
        while _complete_rows(metrics) < target:
            assert proc.poll() is None
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    rows = RunFolder(path, {"n": 1}, tensorboard=False).rows()
    assert [r["episode"] for r in rows] == list(range(len(rows)))
    assert all(r["ret"] == r["episode"] * 0.5 and r["note"] == "x" * 200 for r in rows)


def test_checkpoint_and_plot_paths(tmp_path):
    folder = RunFolder(tmp_path, {}, tensorboard=False)
    assert folder.checkpoint_dir == tmp_path / "checkpoints" and folder.checkpoint_dir.is_dir()
    assert folder.plot_path("curve") == tmp_path / "plots" / "curve.png"
    assert folder.plot_path("curve.svg").suffix == ".svg"


def test_tensorboard_events_hold_the_logged_scalars(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    with RunFolder(tmp_path, {}, tensorboard=True) as folder:
        for i in range(4):
            folder.log(seed=2, episode=i, ret=i * 0.25, name="a")
    acc = EventAccumulator(str(tmp_path))
    acc.Reload()
    assert acc.Tags()["scalars"] == ["seed=2/name=a/ret"]  # text columns join the group
    assert [(e.step, e.value) for e in acc.Scalars("seed=2/name=a/ret")] == [(i, i * 0.25) for i in range(4)]


# --------------------------------------------------------------------------- plots

def test_mean_ci_is_the_student_t_interval():
    x = np.random.default_rng(1).normal(size=(10, 3))
    mean, half, n = mean_ci(x)
    low, high = stats.t.interval(0.95, 9, loc=x.mean(0), scale=stats.sem(x, axis=0))
    assert n == 10
    np.testing.assert_allclose(mean - half, low)
    np.testing.assert_allclose(mean + half, high)
    assert np.isnan(mean_ci(x[:1])[1]).all()


def test_plot_curves_writes_png_and_checks_shapes(tmp_path):
    rng = np.random.default_rng(0)
    path = plot_curves({"a": rng.random((5, 30)), "b": rng.random((1, 30)) + 1}, tmp_path / "p" / "c.png",
                       title="t", logy=True)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="seeds × points"):
        plot_curves({"a": np.zeros((2, 2, 2))}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="has 3 points but x has 2"):
        plot_curves({"a": np.zeros((2, 3))}, tmp_path / "x.png", x=np.arange(2))


def test_summary_table_is_markdown_with_iqm_interval_and_counts():
    values = np.array([1.0, 2.0, 3.0, 4.0])
    text = summary_table({"options": values, "prims": np.array([4.0, np.nan]), "none": np.array([np.nan])},
                         metric="steps")
    ci = interval(values, iqm)
    assert ci.point == 2.5                                     # the mean of the middle half (2, 3)
    assert text.splitlines() == [
        "| variant | steps: IQM [95% CI] | mean | n seeds |", "|---|---|---|---|",
        f"| options | 2.5 [{ci.low:.3g}, {ci.high:.3g}] | 2.5 | 4 |", "| prims | 4 [4, 4] | 4 | 1 |",
        "| none | — | — | 0 |"]


def test_log_many_and_prune_incomplete_batches(tmp_path):
    folder = RunFolder(tmp_path, {}, tensorboard=False)
    folder.log_many([{"seed": s, "episode": e, "steps": 10 * s + e} for s in (0, 1) for e in range(4)])
    with open(tmp_path / "metrics.csv", "a") as f:       # seed 2's batch cut after two rows and a torn one
        f.write("2,0,20\n2,1,21\n2,2")
    folder.close()
    resumed = RunFolder(tmp_path, {}, tensorboard=False)
    assert resumed.prune_incomplete(("seed",), count=4) == {(0,), (1,)}
    resumed.log_many([{"seed": 2, "episode": e, "steps": 20 + e} for e in range(4)])
    assert [(r["seed"], r["episode"], r["steps"]) for r in resumed.rows()] == [
        (s, e, 10 * s + e) for s in (0, 1, 2) for e in range(4)]
    with pytest.raises(RunFolderError, match="unexpected"):
        resumed.log_many([{"seed": 3, "episode": 0, "steps": 1}, {"seed": 3, "episode": 1, "steps": 1, "x": 0}])
    assert len(resumed.rows()) == 12                     # a bad batch writes nothing
