"""The discovered-subgoals picture: the benchmark's headline options on the four rooms and on a random layout.

``python docs/img/make_subgoals_plot.py [--replot]`` (a few seconds) discovers the headline options of
``benchmarks/bench_discovery.py`` — betweenness subgoals (Şimşek & Barto 2008, "Skill characterization
based on betweenness") whose options may start only within ``RADIUS`` expected steps of their subgoal
(:func:`options.discovery.limit_initiation`) — on the goal-free four rooms of Sutton, Precup & Singh
(1999) and on :func:`worlds.layout_gen.random_layout` seed ``LAYOUT_SEED``, writes the maps, the subgoal
cells, the cells where some option may start and the dead-end rooms to ``discovered_subgoals_grid.json``,
and draws ``discovered_subgoals_grid.png`` from that file: walls black, subgoals red dots, the
initiation cells as small blue squares, dead-end rooms (one door, :func:`options.room_options.dead_end_rooms`) tinted
orange.  ``--replot`` redraws from the saved JSON without discovering anything.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from benchmarks.bench_discovery import HEADLINE, RADIUS  # noqa: E402
from options.discovery import discover  # noqa: E402
from options.graph import bottlenecks, transition_graph  # noqa: E402
from options.room_options import dead_end_rooms  # noqa: E402
from worlds.grid import slip_model, successor_table  # noqa: E402
from worlds.layout import Layout  # noqa: E402
from worlds.layout_gen import random_layout  # noqa: E402
from worlds.layouts import FOUR_ROOMS  # noqa: E402

LAYOUT_SEED = 0
DATA = HERE / "discovered_subgoals_grid.json"
IMAGE = HERE / "discovered_subgoals_grid.png"


def measure() -> list[dict]:
    """Per map: its text, the headline subgoal cells, the initiation cells and the dead-end room cells."""
    out = []
    for title, layout in (("four rooms", FOUR_ROOMS), (f"random layout (seed {LAYOUT_SEED})",
                                                        random_layout(LAYOUT_SEED))):
        n = layout.n_cells
        P = slip_model(successor_table(layout), np.zeros(n, bool), 0.0)
        subgoals = bottlenecks(transition_graph(layout), HEADLINE["k"])
        options = discover(HEADLINE["method"], P, layout, HEADLINE["k"], radius=HEADLINE["radius"])
        init = np.any([o.init for o in options], axis=0)
        dead = [c for r in dead_end_rooms(layout) for c in sorted(layout.rooms[r])]
        out.append({"title": title, "text": layout.text, "subgoals": [list(layout.cells[s]) for s in subgoals],
                    "initiation": [list(layout.cells[s]) for s in np.flatnonzero(init)],
                    "dead_end": [list(c) for c in dead], "n_options": len(options)})
    return out


def draw(maps: list[dict]) -> None:
    fig, axes = plt.subplots(1, len(maps), figsize=(5.2 * len(maps), 5.4))
    for ax, m in zip(np.atleast_1d(axes), maps):
        layout = Layout.from_string(m["text"])
        img = np.ones((layout.height, layout.width, 3))
        for r, c in layout.walls:
            img[r, c] = 0.0
        for r, c in m["dead_end"]:
            img[r, c] = (1.0, 0.85, 0.6)
        ax.imshow(img, interpolation="nearest")
        rows, cols = zip(*m["initiation"])
        ax.scatter(cols, rows, s=10, c="tab:blue", marker="s", zorder=2, label="an option may start")
        rows, cols = zip(*m["subgoals"])
        ax.scatter(cols, rows, s=60, c="red", edgecolors="black", zorder=3, label="subgoal")
        ax.set_title(f"{m['title']}: {len(m['subgoals'])} subgoals, {m['n_options']} options", fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"Betweenness subgoals (red); blue squares: an option may start (≤ {RADIUS:g} expected steps "
                 "from its subgoal); "
                 "orange: dead-end room", fontsize=10)
    fig.tight_layout()
    fig.savefig(IMAGE, dpi=110)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if "--replot" not in argv:
        DATA.write_text(json.dumps(measure(), indent=1) + "\n", encoding="utf-8")
    draw(json.loads(DATA.read_text(encoding="utf-8")))


if __name__ == "__main__":
    main()
