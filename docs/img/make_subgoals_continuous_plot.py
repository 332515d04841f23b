"""The picture of option discovery in the continuous four rooms: sampled cells, discovered subgoals, skill paths.

``python docs/img/make_subgoals_continuous_plot.py [--replot]`` (about 10 s) runs the sampling, discovery
and skill training of :mod:`benchmarks.experiments.discovery_continuous` (default configuration, seed 0),
runs every trained skill once from a held-out start (its region's cell farthest from the subgoal), writes
the graph, the regions, the subgoals and the trajectories to ``discovered_subgoals_continuous.json`` and
draws ``discovered_subgoals_continuous.png``: walls in grey, the sampled graph's cells (dots) and edges,
each region tinted, the betweenness bottlenecks (×) and the doorways they move to (stars), and the skill
trajectories (start ○, end ●).  ``--replot`` draws from the JSON only.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from benchmarks.experiments.discovery_continuous import (DiscoveryContinuousConfig, discover_subgoals,  # noqa: E402
                                                        run_skill, sample, subgoal_structure, train_skills)
from worlds import physics  # noqa: E402
from worlds.four_rooms import FourRoomsEnv  # noqa: E402
from worlds.layouts import FOUR_ROOMS  # noqa: E402

JSON = HERE / "discovered_subgoals_continuous.json"
PNG = HERE / "discovered_subgoals_continuous.png"


def measure() -> dict:
    """Sample, discover, train; one held-out trajectory per skill."""
    layout, config = FOUR_ROOMS, DiscoveryContinuousConfig()
    samples = sample(config, layout)
    found, subgoals = discover_subgoals(samples.graph, config.n_subgoals, config.suppress, config.doorway_ratio)
    options, _, records, steps = train_skills(samples, subgoals, config)
    regions, structure = subgoal_structure(samples.graph, subgoals)
    env = FourRoomsEnv(layout, max_episode_steps=1000)
    env.reset(seed=123)
    paths = []
    for (g, _, init), option in zip(structure, options):
        far = max((s for s in init if s != g), key=lambda s: (nx.shortest_path_length(samples.graph, s, g), s))
        start = np.array(physics.cell_center(layout, layout.cells[far])) + np.array([0.12, -0.15])
        reached, S, _, S2 = run_skill(env, option, g, start, config.time_limit)
        xy = np.vstack([S[:, :2], S2[-1:, :2]])
        paths.append({"option": option.name, "reached": reached, "xy": xy.round(3).tolist()})
    cell = lambda s: list(layout.cells[s])  # noqa: E731
    return {"height": layout.height, "width": layout.width, "walls": [list(c) for c in sorted(layout.walls)],
            "cells": [cell(s) for s in sorted(samples.graph.nodes)],
            "edges": [[cell(u), cell(v)] for u, v in sorted(samples.graph.edges)],
            "regions": [[cell(s) for s in reg] for reg in regions], "bottlenecks": [cell(s) for s in found],
            "subgoals": [cell(s) for s in subgoals], "sample_steps": samples.steps, "skill_check_steps": steps,
            "heldout_success": [r["heldout_success"] for r in records], "trajectories": paths}


def draw(data: dict, path: Path) -> None:
    """The picture (module docstring) from the measured ``data``."""
    H = data["height"]
    centre = lambda c: (c[1] + 0.5, H - 1 - c[0] + 0.5)  # noqa: E731
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    for r, c in data["walls"]:
        ax.add_patch(plt.Rectangle((c, H - 1 - r), 1, 1, color="0.45", lw=0))
    tints = plt.cm.Pastel1(np.arange(len(data["regions"])))
    for tint, region in zip(tints, data["regions"]):
        for r, c in region:
            ax.add_patch(plt.Rectangle((c, H - 1 - r), 1, 1, color=tint, lw=0))
    for a, b in data["edges"]:
        (x0, y0), (x1, y1) = centre(a), centre(b)
        ax.plot([x0, x1], [y0, y1], color="0.7", lw=0.6, zorder=1)
    xy = np.array([centre(c) for c in data["cells"]])
    ax.scatter(xy[:, 0], xy[:, 1], s=6, color="0.4", zorder=2, label="sampled-graph cells")
    b = np.array([centre(c) for c in data["bottlenecks"]])
    ax.scatter(b[:, 0], b[:, 1], marker="x", s=60, color="tab:red", zorder=4, label="betweenness bottlenecks")
    g = np.array([centre(c) for c in data["subgoals"]])
    ax.scatter(g[:, 0], g[:, 1], marker="*", s=240, color="gold", edgecolor="k", zorder=5,
               label="discovered subgoals (doorways)")
    colours = plt.cm.tab10(np.arange(len(data["trajectories"])) % 10)
    for colour, t in zip(colours, data["trajectories"]):
        p = np.array(t["xy"])
        ax.plot(p[:, 0], p[:, 1], color=colour, lw=1.6, zorder=3)
        ax.plot(*p[0], "o", mfc="white", mec=colour, zorder=3)
        ax.plot(*p[-1], "o", color=colour, zorder=3)
    ax.set_xlim(0, data["width"])
    ax.set_ylim(0, H)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ok = sum(t["reached"] for t in data["trajectories"])
    ax.set_title(f"Discovered from {data['sample_steps']} random-drive steps: "
                 f"{ok}/{len(data['trajectories'])} skills reach their subgoal", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Measure (unless ``--replot``), save the JSON, draw the PNG."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replot", action="store_true", help="draw from the saved JSON only")
    args = parser.parse_args(argv)
    if args.replot:
        data = json.loads(JSON.read_text(encoding="utf-8"))
    else:
        data = measure()
        JSON.write_text(json.dumps(data), encoding="utf-8")
    draw(data, PNG)


if __name__ == "__main__":
    main()
