"""Episodes of interaction until a continuous hallway option reaches its hallway from ≥ 0.9 of held-out starts.

* ``model_based_hallway_skill_episodes`` — the model-based skill of
  :mod:`benchmarks.experiments.microdata_hallway` (one 60-step episode of smooth random commands,
  a linear model, MPC along the planner path; one more episode and a refit while below the goal),
  the random episode included; median over the eight hallway options × seeds 0–9, 20 held-out
  starts each (``seds_hallway.room_starts`` over the room, ``seds_hallway.success``).  Peers, counted
  the same way from the same starts: the DMP imitated from planner demonstrations, then CEM-refined
  (``peer``), and the CEM-trained stable linear policy from ``train_skill``'s initial parameters
  (target at the hallway; ``cem_peer_value``) and from its target at the room's centre
  (``cem_room_value``).  ``explore8_value``: the model-based count when the random episode is only
  8 steps (seed 0), so that the refit loop has to work.  A count that does not reach the goal
  (10 episodes; 8 CEM generations of 80 episodes) is ``None`` in the per-option lists and makes
  the median ``None`` once it is most of them.  Beside the median, the IQM over options × seeds
  with its 95 % stratified-bootstrap interval (the seeds of each option resampled), the DMP peer's,
  and the probability that a model-based count is below a DMP count (``_report.seed_summary``; a
  count that does not reach the goal is its budget + 1, 11 or 641 episodes, in the IQM and loses
  to every count that does).

``python -m benchmarks._microdata_hallway``
"""

from __future__ import annotations

import time

import numpy as np


from benchmarks._report import emit, seed_summary
from benchmarks.experiments.microdata_hallway import MicrodataHallwayConfig, model_based_episodes, peer_episodes

SEEDS = tuple(range(10))
OPTIONS = tuple(range(8))


def _median(counts: list) -> float | None:
    m = float(np.median([np.inf if c is None else c for c in counts]))
    return m if np.isfinite(m) else None


def _by_seed(counts: list) -> list[list]:
    """The seed-major list of counts as rows of seeds × columns of options."""
    return [counts[k:k + len(OPTIONS)] for k in range(0, len(counts), len(OPTIONS))]


def figures() -> None:
    """Run the model-based loop and the three peers on every option and seed; emit the figure."""
    t = time.process_time()
    ours = [model_based_episodes(i, MicrodataHallwayConfig(seed=s))["episodes"] for s in SEEDS for i in OPTIONS]
    t_ours = time.process_time() - t
    short = [model_based_episodes(i, MicrodataHallwayConfig(seed=0, explore_steps=8))["episodes"] for i in OPTIONS]
    t = time.process_time()
    peers = {kind: [peer_episodes(kind, i, MicrodataHallwayConfig(seed=s))["episodes"] for s in SEEDS for i in OPTIONS]
             for kind in ("dmp", "stable_linear", "stable_linear_room")}
    t_peers = time.process_time() - t
    value, dmp = _median(ours), _median(peers["dmp"])
    config = MicrodataHallwayConfig()
    peer_budget = config.max_generations * config.es_popsize * config.train_starts
    emit("model_based_hallway_skill_episodes", value, "episodes",
         "DMP imitated from planner demonstrations, CEM-refined", dmp,
         value / dmp if value is not None and dmp else None,
         cem_peer="CEM stable linear policy, target initialised at the hallway",
         cem_peer_value=_median(peers["stable_linear"]),
         cem_room_value=_median(peers["stable_linear_room"]),
         cem_room_reached=sum(c is not None for c in peers["stable_linear_room"]),
         explore8_value=_median(short), per_option=ours, explore8_per_option=short,
         peer_per_option=peers["dmp"], cem_per_option=peers["stable_linear"],
         cem_room_per_option=peers["stable_linear_room"], options=len(OPTIONS), seeds=len(SEEDS),
         heldout_starts=config.heldout_starts, cpu_s=round(t_ours, 1), peer_cpu_s=round(t_peers, 1),
         **seed_summary(_by_seed(ours), _by_seed(peers["dmp"]), higher_is_better=False,
                        cap=config.max_episodes + 1, peer_cap=peer_budget + 1))


if __name__ == "__main__":
    figures()
