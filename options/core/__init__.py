"""The kernel of Skillworks: what every other module stands on.

* :mod:`options.core.transition` — the one transition type ``(obs, action, reward, next_obs, discount,
  terminated, truncated)`` with its duration ``k``, for primitive steps and options alike;
* :mod:`options.core.protocol` — the learner protocol (stable-baselines3's verbs) and its base class;
* :mod:`options.core.rollout` — the one primitive-level loop of every learner over primitive actions;
* :mod:`options.core.checkpoint` — the checkpoint format (one file: JSON header and numeric arrays);
* :mod:`options.core.saveable` — :class:`~options.core.saveable.Checkpointable`, the one save/load base
  of every learner, estimator, skill, policy and region;
* :mod:`options.core.values` and :mod:`options.core.representations` — the Monte-Carlo and TD
  estimators shared by every level, over tabular or linear representations;
* :mod:`options.core.checks` — the shared checks of settings.

The kernel imports nothing else of Skillworks (``worlds`` would be allowed; it needs none of it).
"""
