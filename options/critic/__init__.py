"""Option-critic (Bacon, Harb & Precup 2017): exact theory, a tabular learner and a torch learner.

* :mod:`options.critic.theory` — ``π_θ = softmax(θ/T)``, ``β_ϑ = σ(ϑ)``, the exact
  option values ``Q_Ω, Q_U, U, V_Ω`` of the augmented chain (optionally with a
  deliberation cost η per termination, Harb et al. 2018), the intra-option
  policy and termination gradient theorems, ``J = Σ d0 V_Ω`` and the optimal floor;
* :mod:`options.critic.tabular` — :class:`TabularOptionCritic` (Algorithm 1 of the
  paper on an exact model of the world);
* :mod:`options.critic.neural` — :class:`TorchOptionCritic` (the same losses on an MLP).

Both learners speak the protocol of :mod:`options.core.protocol`.
"""

from .neural import TorchOptionCritic, TorchOptionCriticConfig
from .tabular import ModelSampler, OptionCriticConfig, TabularOptionCritic, WorldError
from .theory import (
    ExactOptionValues, boltzmann, exact_objective, exact_option_values, mean_floor, policy_gradient_theorem,
    sigmoid, start_distribution, termination_gradient_theorem,
)

__all__ = [
    "ExactOptionValues", "boltzmann", "sigmoid", "exact_option_values", "exact_objective",
    "policy_gradient_theorem", "termination_gradient_theorem", "start_distribution", "mean_floor",
    "OptionCriticConfig", "WorldError", "ModelSampler", "TabularOptionCritic",
    "TorchOptionCriticConfig", "TorchOptionCritic",
]
