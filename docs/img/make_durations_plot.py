"""The option-duration picture: mean option duration of the tabular option-critic with a deliberation cost.

``python docs/img/make_durations_plot.py [--replot]`` (a source checkout; about a minute on 2 cores) runs the
option-duration study of ``skillworks option-critic`` (:mod:`skillworks.experiments.option_critic`): OC 4 on the
four-rooms transfer task with the paper's moves (``bacon2017``), seeds 0–9, deliberation costs η = 0, 0.01,
0.02 (Harb, Bacon, Klissarov & Precup 2018, "When waiting is not an option: learning options with a
deliberation cost"), and writes the study's ``durations.json`` to ``option_durations.json``; then draws
``option_durations.png`` from that file: per block of 20 episodes the mean option duration
``Σ steps / Σ decisions`` (primitive steps per option execution), mean over seeds with its 95 % band.
``--replot`` redraws the PNG from the saved JSON only.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from skillworks.experiments.option_critic import TransferConfig, plot_durations, run  # noqa: E402

DATA, PICTURE = HERE / "option_durations.json", HERE / "option_durations.png"
CONFIG = TransferConfig(variants=(), seeds=10, seed=0, dynamics="bacon2017", duration_costs=(0.0, 0.01, 0.02))


def measure() -> dict:
    """Run the duration study in a scratch run folder; its ``durations.json`` record."""
    with tempfile.TemporaryDirectory() as scratch:
        run(CONFIG, Path(scratch) / "run", progress=False, tensorboard=False)
        return json.loads((Path(scratch) / "run" / "durations.json").read_text(encoding="utf-8"))


def draw(record: dict, path: Path) -> None:
    """``option_durations.png`` from a ``durations.json`` record."""
    seeds = len(next(iter(record["last_100"].values())))
    means = ", ".join(f"η={eta:g}: {sum(v) / len(v):.2f}"
                      for eta, v in zip(record["costs"].values(), record["last_100"].values(), strict=True))
    plot_durations(record["blocks"], path, record["block"],
                   title=f"Option durations, four rooms ({record['dynamics']} moves), OC 4, {seeds} seeds\n"
                         f"last 100 episodes: {means}")


if __name__ == "__main__":
    if "--replot" not in sys.argv[1:]:
        DATA.write_text(json.dumps(measure(), indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    draw(json.loads(DATA.read_text(encoding="utf-8")), PICTURE)
