"""Tabular option-critic on the four-rooms transfer task (Bacon, Harb & Precup 2017).

Per seed: uniform non-goal starts, goal G1 (east doorway) for 1000 episodes, then
a random cell of the lower-right room for 1000 more; γ = 0.99.  The ``oc*`` figures
without a rule in their name use Sutton, Precup & Singh's moves (``sutton1999``: slip
replaces the intended move, 2/3 intended, 1/9 each other move).  Reported, averaged over seeds:

* episodes/s of the learner (all 2000 episodes, 4 options), against the ≈ 27
  episodes/s recorded for the published reference code on this kind of machine
  (recorded on this kind of machine; it is not installable here, so it is not re-run side by side);
* mean steps per episode over episodes 900–1000 and 1900–2000 for 4 and 8
  options, divided by the optimal floor (value iteration: mean over uniform
  starts of the optimal expected steps) of the goal in force — for 1900–2000 the
  mean over seeds of the floors of the goals actually drawn.

Two configurations run: the library's defaults (the paper's learning rates and
ε, Q_Ω baseline, temperature 0.1) give the figure lines; the published code's
run (temperature 1e-2, no baseline) is printed beside them and on lines of its
own (``oc4_reference_hparams_*``).  The peer ratios compare with the reference
code's recorded steps over *its own* floors (its dynamics slip after the move:
floors 8.4 and 9.5); its recorded steps are the 0-based index of the last step,
so one step is added to each before dividing.

With the paper's moves (``bacon2017``: a failed move, probability 1/3, goes to a uniformly
drawn empty adjacent cell; floor 12.06 for G1), the library's defaults, 4 options:

* ``oc4_bacon2017_steps_900_1000_over_floor`` / ``oc4_bacon2017_steps_1900_2000_over_floor`` —
  the mean over seeds of each seed's mean steps over episodes 900–1000 / 1900–2000 divided
  by the bacon2017 floor of the goal in force for that seed, with the IQM of those per-seed
  ratios and its 95 % stratified-bootstrap interval (``benchmarks._report.seed_summary``);
* ``oc4_option_duration_eta<η>`` for η = 0, 0.01, 0.02 (the deliberation costs of Harb,
  Bacon, Klissarov & Precup 2018, "When waiting is not an option") — the mean option
  duration, primitive steps per option execution ``Σ steps / Σ decisions`` over episodes
  1900–2000, mean over seeds, with IQM and interval.

Also printed: ``intra_option_value_error``, the RMS error of intra-option
Q-learning's option values after 200k uniformly random primitive steps against the
exact ``Q_O*`` of the hallway options (:func:`skillworks.experiments.option_learning.intra_option_value_error`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks._report import emit, seed_summary
from options.critic import OptionCriticConfig, mean_floor
from skillworks.experiments.option_critic import (
    four_rooms, four_rooms_transfer, option_durations, transfer_goals,
)
from worlds.grid import GridWorld
from worlds.layouts import G1

ROOT = Path(__file__).resolve().parent.parent

SEEDS = range(10)
DELIBERATION_COSTS = (0.0, 0.01, 0.02)
PEER = "reference option-critic code (recorded)"
PEER_EPS = 27.0
# Recorded steps of the reference code, +1 for its 0-based step count, over its own floors.
PEER_RATIO = {"oc4_900": (12.4 + 1) / 8.4, "oc4_1900": (31.7 + 1) / 9.5, "oc8_1900": (18.9 + 1) / 9.5}


def run(config_for_seed, n_options: int, dynamics: str = "sutton1999") -> dict:
    runs = [four_rooms_transfer(config_for_seed(n_options, seed), dynamics=dynamics) for seed in SEEDS]
    steps = np.stack([r.steps for r in runs])
    switches = np.stack([r.switches for r in runs])
    early, late = steps[:, 900:1000].mean(axis=1), steps[:, 1900:2000].mean(axis=1)
    floor_a = runs[0].floor_before
    floors_b = np.array([r.floor_after for r in runs])
    seconds = sum(r.seconds for r in runs)
    return {"early": early, "late": late, "floor_a": floor_a, "floor_b": float(floors_b.mean()),
            "early_ratio": early / floor_a, "late_ratio": late / floors_b,
            "eps": steps.shape[0] * steps.shape[1] / seconds, "sps": steps.sum() / seconds,
            "goals": [r.goal for r in runs], "switch": switches[:, 900:1000].mean(),
            "duration": option_durations(steps, switches + 1, slice(1900, 2000))}


def main() -> None:
    floor_a = mean_floor(GridWorld(start=None, goal=G1))
    goal_floors = [mean_floor(GridWorld(start=None, goal=g)) for g in transfer_goals()]
    print("Four-rooms option-critic transfer (Bacon et al. 2017), slip replaces the move (2/3, 1/9 ×3)")
    print(f"optimal floor, original goal G1 {G1}: {floor_a:.3f} steps (value iteration, uniform non-goal starts)")
    print(f"optimal floor, new goals (20 cells of the lower-right room): mean {np.mean(goal_floors):.3f}, "
          f"range {min(goal_floors):.3f}–{max(goal_floors):.3f}")
    print(f"seeds: {len(SEEDS)}")

    default = {m: run(lambda m, s: OptionCriticConfig(n_options=m, seed=s), m) for m in (4, 8)}
    bacon = {eta: run(lambda m, s, eta=eta: OptionCriticConfig(n_options=m, deliberation_cost=eta, seed=s), 4,
                      "bacon2017") for eta in DELIBERATION_COSTS}
    ref4 = run(lambda m, s: OptionCriticConfig.reference(n_options=m, seed=s), 4)
    for label, res in [("defaults, 4 options", default[4]), ("defaults, 8 options", default[8]),
                       ("reference hyper-parameters (T=1e-2, no baseline), 4 options", ref4)]:
        print(f"\n{label}: {res['eps']:.0f} episodes/s ({res['sps']:.0f} steps/s)")
        print(f"  episodes 900–1000:   {res['early'].mean():6.2f} steps (seeds {np.round(res['early'], 1).tolist()})"
              f"  floor {res['floor_a']:.2f}  ratio {res['early'].mean() / res['floor_a']:.3f}")
        print(f"  episodes 1900–2000:  {res['late'].mean():6.2f} steps (seeds {np.round(res['late'], 1).tolist()})"
              f"  floor of drawn goals {res['floor_b']:.2f}  ratio {res['late'].mean() / res['floor_b']:.3f}")
        print(f"  option switches per episode at 900–1000: {res['switch']:.1f}")
    print(f"\ndrawn goals: {default[4]['goals']}")
    print("targets (4 options): ≤ 1.3× floor at 900–1000, ≤ 2× floor at 1900–2000; ≥ 10× 27 episodes/s\n")

    d4, d8 = default[4], default[8]
    emit("oc_episodes_per_s", round(d4["eps"], 1), "episodes/s", PEER, PEER_EPS, round(d4["eps"] / PEER_EPS, 2))
    for name, value, key in [("oc4_steps_900_1000_over_floor", d4["early"].mean() / d4["floor_a"], "oc4_900"),
                             ("oc4_steps_1900_2000_over_floor", d4["late"].mean() / d4["floor_b"], "oc4_1900"),
                             ("oc8_steps_1900_2000_over_floor", d8["late"].mean() / d8["floor_b"], "oc8_1900")]:
        emit(name, round(value, 3), "× optimal floor", PEER, round(PEER_RATIO[key], 3), round(value / PEER_RATIO[key], 3))
    for name, value, key in [("oc4_reference_hparams_steps_900_1000_over_floor",
                              ref4["early"].mean() / ref4["floor_a"], "oc4_900"),
                             ("oc4_reference_hparams_steps_1900_2000_over_floor",
                              ref4["late"].mean() / ref4["floor_b"], "oc4_1900")]:
        emit(name, round(value, 3), "× optimal floor", PEER, round(PEER_RATIO[key], 3), round(value / PEER_RATIO[key], 3))
    bacon_figures(bacon)
    intra_option_figure()


def bacon_figures(bacon: dict) -> None:
    """The ``oc4_bacon2017_*`` and ``oc4_option_duration_eta*`` figures (module docstring)."""
    floor_a = mean_floor(four_rooms(G1, "bacon2017"))
    goal_floors = [mean_floor(four_rooms(g, "bacon2017")) for g in transfer_goals()]
    res = bacon[0.0]
    print(f"\nthe paper's moves (bacon2017: a failed move goes to a random empty adjacent cell), 4 options, "
          f"defaults: floor G1 {floor_a:.3f}, new goals mean {np.mean(goal_floors):.3f} "
          f"(range {min(goal_floors):.3f}–{max(goal_floors):.3f})")
    for eta, r in bacon.items():
        print(f"  η = {eta:g}: episodes 900–1000 {r['early'].mean():6.2f} steps "
              f"(ratio {r['early_ratio'].mean():.3f}), "
              f"1900–2000 {r['late'].mean():6.2f} steps (ratio {r['late_ratio'].mean():.3f}), option duration "
              f"{r['duration'].mean():.3f} steps (seeds {np.round(r['duration'], 2).tolist()})")
    print("targets: ≤ 1.3× floor at 900–1000, ≤ 2× floor at 1900–2000 (η = 0)\n")
    for name, key, floor in [("oc4_bacon2017_steps_900_1000_over_floor", "early_ratio", floor_a),
                             ("oc4_bacon2017_steps_1900_2000_over_floor", "late_ratio", res["floor_b"])]:
        emit(name, round(float(res[key].mean()), 3), "× optimal floor (bacon2017 moves)", seeds=len(SEEDS),
             floor=round(floor, 3), **seed_summary(res[key]))
    for eta, r in bacon.items():
        emit(f"oc4_option_duration_eta{eta:g}", round(float(r["duration"].mean()), 3),
             "primitive steps per option, episodes 1900–2000 (bacon2017 moves)", deliberation_cost=eta,
             seeds=len(SEEDS), **seed_summary(r["duration"]))


def intra_option_figure() -> float:
    """Figure ``intra_option_value_error``: RMS |Q − Q_O*| of intra-option Q-learning from random behaviour."""
    from skillworks.experiments.option_learning import intra_option_value_error

    rms = intra_option_value_error()
    worst = intra_option_value_error(metric="max")
    print("\nintra-option Q-learning, 200k random primitive steps, hallway options, G1, 2/3 moves: "
          f"RMS error {rms:.4f}, max error {worst:.4f} (vs exact option values)")
    emit("intra_option_value_error", round(rms, 6), "RMS |Q-Q_O*| after 200k random steps")
    return rms


if __name__ == "__main__":
    main()
