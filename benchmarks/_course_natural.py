"""Episodes to a return level on the lecture pendulum: episodic natural actor-critic against REINFORCE.

Set-up (:mod:`skillworks.experiments.pendulum_natural`): ``worlds/Pendulum-v0`` (100 steps from
hanging at rest), the softmax policy over the periodic features (54 parameters, uniform at
the start); a run reaches the level at the first episode whose last 20 undiscounted
returns average ≥ −740, the return REINFORCE with its TD(0) baseline reaches at the end of
the course's 1000-episode budget (median over seeds 1–5 of its last-100-episode mean: −735).
Every learning episode counts; a run stops at the level or at 1000 episodes (then ∞).  Medians over seeds 1–5.

Ours: :class:`skills.natural.EpisodicNAC` (Peters & Schaal 2008), 10 episodes per
regression, ``γ = 1``, ridge 1e-3, step 0.1.  Peer: :class:`skills.gradients.Reinforce` with
the baseline, as the course runs it (SGD, step 1e-6); REINFORCE without a baseline (step
1e-7) rides along.  With a 20-episode window no run can reach the level before episode
20, so when NAC sits there the ratio is a lower bound; the NAC episodes to the harder level
−500 (which neither REINFORCE reaches within its budget) are reported beside it.

Figure ``pendulum_nac_vs_reinforce``: value = NAC's median episodes, ratio = REINFORCE
(baseline) episodes / NAC episodes; beside them the IQM over the seeds with its 95 %
stratified-bootstrap interval, REINFORCE's, and the probability that a NAC run needs fewer
episodes than a REINFORCE run (``_report.seed_summary``; a run that never reaches the level counts
as ``BUDGET + 1`` in the IQM and loses to every run that does).
``python -m benchmarks._course_natural`` (about 2–4 min).
"""

from __future__ import annotations


import numpy as np


from benchmarks._report import emit, seed_summary
from skillworks.experiments.pendulum_natural import (BUDGET, SEEDS, THRESHOLD, WINDOW,
                                                     pendulum_nac_vs_reinforce)

HARDER = -500.0


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def figures() -> None:
    """Emit ``pendulum_nac_vs_reinforce`` (seeds 1–5, level −740, 20-episode window, 1000-episode budget)."""
    res = pendulum_nac_vs_reinforce(SEEDS, THRESHOLD, WINDOW, BUDGET)
    nac, ref, plain = (res[m] for m in ("episodic NAC", "REINFORCE with baseline", "REINFORCE without baseline"))
    harder = pendulum_nac_vs_reinforce(SEEDS, HARDER, WINDOW, BUDGET, methods=("episodic NAC",))["episodic NAC"]
    emit("pendulum_nac_vs_reinforce", _finite(nac["median"]), "episodes", "REINFORCE (skillworks, with baseline)",
         _finite(ref["median"]), res["ratio"], per_seed=[_finite(v) for v in nac["episodes"]],
         peer_per_seed=[_finite(v) for v in ref["episodes"]],
         without_baseline_median=_finite(plain["median"]),
         without_baseline_per_seed=[_finite(v) for v in plain["episodes"]],
         threshold=THRESHOLD, window=WINDOW, budget_episodes=BUDGET, ratio_is_lower_bound=bool(nac["median"] <= WINDOW),
         nac_median_to_harder=_finite(harder["median"]), harder_threshold=HARDER,
         nac_per_seed_to_harder=[_finite(v) for v in harder["episodes"]],
         **seed_summary(nac["episodes"], ref["episodes"], higher_is_better=False, cap=BUDGET + 1, peer_cap=BUDGET + 1))


if __name__ == "__main__":
    figures()
