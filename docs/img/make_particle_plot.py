"""The README's micro-data picture: episodes to solve the particle task, per method, IQM with 95 % intervals.

``python docs/img/make_particle_plot.py [--replot]`` (a source checkout with the ``bench`` extra; about 5 min on 2
cores) runs every optimiser and model-based method on the structured (stable-linear) particle policy for
seeds 1–10 exactly as the benchmarks do (``benchmarks/bench_es.py``, ``_course_reps.py``,
``_microdata_bo.py``, ``bench_microdata.py``), writes the episodes per seed to
``particle_episodes.json`` and draws ``particle_episodes.png``: one row per method, every seed as a dot,
the IQM over seeds and its 95 % stratified-bootstrap interval (:mod:`skillworks.stats`). A seed that does
not solve within a method's budget counts as budget + 1 and is drawn hollow.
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
sys.path.insert(0, str(HERE.parents[1] / "benchmarks"))

from benchmarks.bench_es import BUDGET, episodes, optimisers, pycma_direct, task  # noqa: E402
from benchmarks.bench_microdata import model_based, mpc_controller, policy_on_model  # noqa: E402
from skills import optimizers as O  # noqa: E402
from skills.bayesopt import BayesOpt  # noqa: E402
from skills.policies import particle_structured  # noqa: E402
from skills.reps import REPS  # noqa: E402
from skillworks.stats import interval, iqm  # noqa: E402
from worlds.particle import SOLVED_RETURN  # noqa: E402

SEEDS = tuple(range(1, 11))
BO_BUDGET = 100
BO_BOX = (np.array([-4.0, -4.0, -4.0, -4.0, 0.0, 0.0]), np.full(6, 4.0))


def measure() -> dict[str, dict]:
    """Episodes to solve per seed (``inf``: not within ``budget``), by method."""
    policy = particle_structured()
    returns, x0, scale = task(policy), np.zeros(6), policy.param_scale()
    makers = optimisers(x0, scale)
    methods = {name: (lambda s, m=makers[name]: episodes(m, returns, s), BUDGET)
               for name in ("lecture ES (σ, corrected)", "CEM (20/5, α = 0.7)", "(1+1)-ES, 1/5 rule",
                            "CMA-ES (ours, σ0 = 1)", "lq-CMA-ES (ours, σ0 = 0.3)")}
    methods["pycma (σ0 = 1)"] = (lambda s: pycma_direct(x0, returns, s), BUDGET)
    methods["REPS (N = 40, ε = 0.5)"] = (lambda s: episodes(
        lambda k: REPS(x0, 2.0 * scale, popsize=40, epsilon=0.5, seed=k), returns, s), BUDGET)

    def bayes(s: int) -> float:
        r = O.maximize(None, BayesOpt(BO_BOX, seed=s), max_evals=BO_BUDGET, batch=returns,
                       target=SOLVED_RETURN, progress=False)
        return float(r.solved_at) if r.solved_at is not None else float("inf")

    methods["Bayesian optimisation (TuRBO)"] = (bayes, BO_BUDGET)
    methods["model-based: stable-linear policy on a learned model"] = (
        lambda s: model_based(policy_on_model, s)[0], BUDGET)
    methods["model-based: iLQR-MPC on a learned model"] = (
        lambda s: model_based(lambda m, _s: mpc_controller(m), s)[0], BUDGET)
    out = {}
    for name, (run, budget) in methods.items():
        out[name] = {"budget": budget, "episodes": [run(s) for s in SEEDS]}
        print(name, out[name]["episodes"], flush=True)
    return out


def draw(results: dict[str, dict], path: Path) -> None:
    names = list(results)
    fig, ax = plt.subplots(figsize=(9.0, 0.42 * len(names) + 1.4), dpi=110)
    right = 1.6 * max(b["budget"] + 1 for b in results.values())
    for row, name in enumerate(names):
        eps = np.array(results[name]["episodes"], dtype=float)
        budget = results[name]["budget"]
        solved = np.isfinite(eps)
        counted = np.where(solved, eps, budget + 1)
        ci = interval(counted, iqm, reps=5000)
        jitter = np.linspace(-0.12, 0.12, len(counted))
        ax.scatter(counted[solved], row + jitter[solved], s=14, color="0.45", zorder=2)
        ax.scatter(counted[~solved], row + jitter[~solved], s=14, facecolors="none", edgecolors="0.45", zorder=2)
        ax.plot([ci.low, ci.high], [row, row], color="C0", linewidth=3, alpha=0.6, zorder=3)
        ax.plot([ci.point], [row], marker="|", markersize=14, color="C0", markeredgewidth=2.5, zorder=4)
        ax.text(right, row, f"{ci.point:.0f} [{ci.low:.0f}, {ci.high:.0f}]", va="center", ha="left", fontsize=8)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    ax.set_ylim(len(names) - 0.5, -1.4)                 # top down, with a header row for the column
    ax.set_xscale("log")
    ax.set_xlim(1.5, right * 6)
    ax.text(right, -0.9, "IQM [95% CI]", va="center", ha="left", fontsize=8, weight="bold")
    ax.set_xlabel("episodes of interaction until a return ≥ −57.615 (log scale)")
    ax.set_title("Particle task, structured policy: episodes to solve, 10 seeds\n"
                 "(dots: seeds, hollow = not solved within the budget; bar: IQM with its 95% bootstrap CI)",
                 fontsize=9)
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def load(path: Path) -> dict[str, dict]:
    """The measured episodes back from ``particle_episodes.json`` (null: not solved)."""
    raw = json.loads(path.read_text(encoding="utf-8"))
    return {name: {"budget": r["budget"], "episodes": [float("inf") if e is None else e for e in r["episodes"]]}
            for name, r in raw.items()}


if __name__ == "__main__":
    data = HERE / "particle_episodes.json"
    if "--replot" in sys.argv[1:]:                     # redraw from the saved numbers
        draw(load(data), HERE / "particle_episodes.png")
        sys.exit(0)
    results = measure()
    plain = {name: {"budget": r["budget"], "episodes": [e if np.isfinite(e) else None for e in r["episodes"]]}
             for name, r in results.items()}                     # JSON has no inf: unsolved is null
    data.write_text(json.dumps(plain, indent=1) + "\n", encoding="utf-8")
    draw(results, HERE / "particle_episodes.png")
