"""Skills: the skill protocol, DMPs, policies, black-box optimisers and policy gradients."""

from .dmp import DMP, DMPError, ObstacleAvoidance, PointMass  # noqa: E402
from .policies import (GaussianPolicy, LinearPolicy, MLPPolicy, PeriodicFeatures, SoftmaxPolicy,  # noqa: E402
                       StableLinearPolicy, TorchPolicy, particle_structured, particle_unstructured)
from .optimizers import (CEM, CMAES, FiniteDifference, LectureES, OnePlusOneES,  # noqa: E402
                         maximize, minimize)
from .bayesopt import BayesOpt, BayesOptConfig  # noqa: E402
from .gradients import PPO, ActorCritic, Reinforce, TorchCritic  # noqa: E402
