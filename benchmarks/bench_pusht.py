"""PushT (gym-pusht) through options learned from interaction, beside flat SAC at a stated budget.

Ours (:func:`skillworks.tasks.pusht.learning.learn_and_evaluate`): written motion skills (walk
around the block, press), a push model learned from the pushes made, and a high level that plans
two pushes ahead on it; every env step of learning counts.  Figures, IQM over training seeds with
the 95 % stratified-bootstrap interval (:func:`benchmarks._report.seed_summary`):

* ``pusht_success``: fraction of held-out episodes (reset seeds disjoint from training, at most 300
  steps each, the env's own success rule coverage > 0.95) that succeed; goal ≥ 0.95.  Peer: flat
  SAC (stable-baselines3, ``MlpPolicy``, the state observation, the env's reward) trained for
  ``--sac-steps`` env steps in the same run.  The recorded LeRobot Diffusion Policy figure
  (63.8 % of 500 episodes, trained on 200 human demonstrations) is an extra key.
* ``pusht_mean_steps``: mean length of those episodes; goal ≤ 190.
* ``pusht_env_steps``: all learning interaction per seed; goal ≤ 200 000.
* ``pusht_mean_max_coverage``: mean over held-out episodes of the largest coverage reached.
* ``pusht_other_shape_success``: the same code on an L-shaped block (the T's two bars, the leg
  at one end).

Default: 5 seeds × 30 000 learning steps, 500 held-out episodes (100 for the L), SAC for 10 000
steps on one seed (it runs ≈ 40 steps/s here): about 20 minutes on 2 cores.  ``--full``: SAC for
200 000 steps (about 1.5 h).  ``--quick``: a smoke run of every path in about a minute.
Needs the pusht extra: ``pip install -e ".[pusht]"``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np
from tqdm.auto import tqdm

from benchmarks._report import emit, seed_summary
from skillworks.baselines import flat_success
from skillworks.tasks.pusht.learning import GIVEN_AND_LEARNED, PushTConfig, learn_and_evaluate
from skillworks.tasks.pusht.world import make_world

DIFFUSION_POLICY = 0.638
"""LeRobot's Diffusion Policy checkpoint on PushT: success over 500 episodes (200 human demonstrations)."""
LABEL = "options: written walk and press, learned push model, planned choice of push"


def ours(config: PushTConfig, seeds: int, desc: str) -> list[dict]:
    runs = []
    with tqdm(total=seeds * config.eval_episodes, desc=desc, unit="episode") as bar:
        for seed in range(seeds):
            runs.append(learn_and_evaluate(replace(config, seed=seed), progress=bar.update))
            bar.set_postfix(success=f"{np.mean([r['success'] for r in runs]):.2f}")
    return runs


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=5, help="training seeds of ours (each a full run)")
    p.add_argument("--learn-steps", type=int, default=PushTConfig.learn_steps)
    p.add_argument("--eval-episodes", type=int, default=PushTConfig.eval_episodes)
    p.add_argument("--other-eval-episodes", type=int, default=100)
    p.add_argument("--sac-steps", type=int, default=10_000)
    p.add_argument("--sac-seeds", type=int, default=1)
    p.add_argument("--full", action="store_true", help="flat SAC for 200 000 env steps")
    p.add_argument("--quick", action="store_true", help="a smoke run of every path (about a minute)")
    args = p.parse_args(argv)
    if args.quick:
        args.seeds, args.learn_steps, args.eval_episodes, args.other_eval_episodes = 1, 1500, 2, 2
        args.sac_steps, sac_eval = 200, 1
    else:
        sac_eval = 30
    if args.full:
        args.sac_steps = 200_000
    base = PushTConfig(learn_steps=args.learn_steps, eval_episodes=args.eval_episodes)
    print("given and learned:", json.dumps(GIVEN_AND_LEARNED))
    runs = ours(base, args.seeds, "PushT (T), ours")
    other = ours(replace(base, shape="L", eval_episodes=args.other_eval_episodes), args.seeds, "PushT (L), ours")
    sac = [flat_success(lambda: make_world("T"), "sac", args.sac_steps, seed, eval_episodes=sac_eval,
                        eval_seed=1_000_000) for seed in tqdm(range(args.sac_seeds), desc="flat SAC", unit="seed")]
    sac_success = float(np.median([r["success"] for r in sac]))
    success = [r["success"] for r in runs]
    summary = seed_summary(success)
    emit("pusht_success", float(np.median(success)), "fraction", f"flat SAC at {args.sac_steps} env steps", sac_success,
         None if sac_success == 0 else float(np.median(success)) / sac_success, **summary, label=LABEL,
         eval_episodes=args.eval_episodes, seeds=args.seeds, learn_steps=args.learn_steps,
         sac_seeds=args.sac_seeds, sac_eval_episodes=sac_eval,
         recorded_peer="LeRobot Diffusion Policy (200 demonstrations)", recorded_peer_value=DIFFUSION_POLICY,
         given_and_learned=GIVEN_AND_LEARNED)
    steps = [r["mean_steps"] for r in runs]
    emit("pusht_mean_steps", float(np.median(steps)), "steps", None, None, None,
         **seed_summary(steps, higher_is_better=False), label=LABEL)
    env_steps = [r["env_steps"] for r in runs]
    emit("pusht_env_steps", float(np.median(env_steps)), "env steps", "flat SAC", args.sac_steps,
         float(np.median(env_steps)) / args.sac_steps, label=LABEL)
    cover = [r["mean_max_coverage"] for r in runs]
    emit("pusht_mean_max_coverage", float(np.median(cover)), "fraction", None, None, None, **seed_summary(cover),
         label=LABEL)
    shape = [r["success"] for r in other]
    emit("pusht_other_shape_success", float(np.median(shape)), "fraction", None, None, None, **seed_summary(shape),
         label=LABEL + " (L-shaped block)", eval_episodes=args.other_eval_episodes)


if __name__ == "__main__":
    main()
