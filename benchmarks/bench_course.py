"""The course's learners against the truth and their peers, one JSON line per figure.

* ``cartpole_reinforce_criterion_episode``, ``cartpole_reinforce_greedy_mean``: REINFORCE on
  CartPole-v1 trained to the stability criterion (the last 100 episodes' mean ≥ 475), never to the first
  500-step episode (``_course_cartpole.py``);
* ``pendulum_nac_vs_reinforce``: episodes to the same return on the lecture pendulum, the episodic
  natural actor-critic against REINFORCE (``_course_natural.py``);
* ``pendulum_ddpg_return``, ``project_pendulum_ddpg_return``: DDPG against stable-baselines3's DDPG at
  the same step budget, side by side (``_course_ddpg.py``);
* ``seds_far_start_success``: the SEDS hallway skill against the DMP from starts outside the
  demonstrations' region (``_course_seds.py``);
* ``particle_reps_episodes``: episodic REPS on the particle task against pycma (``_course_reps.py``).

Each part runs alone too: ``python -m benchmarks._course_ddpg``.
"""

from __future__ import annotations

from benchmarks import _course_cartpole
from benchmarks import _course_ddpg
from benchmarks import _course_natural
from benchmarks import _course_reps
from benchmarks import _course_seds


def main() -> None:
    for part in (_course_cartpole, _course_natural, _course_ddpg, _course_seds, _course_reps):
        part.figures()


if __name__ == "__main__":
    main()
