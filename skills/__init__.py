"""Skills: the skill protocol, DMPs, policies, black-box optimisers and policy gradients."""

from .dmp import DMP, DMPError, ObstacleAvoidance, PointMass
from .policies import (GaussianPolicy, LinearPolicy, MLPPolicy, PeriodicFeatures, SoftmaxPolicy,
                       StableLinearPolicy, TorchPolicy, particle_structured, particle_unstructured)
from .optimizers import (CEM, CMAES, FiniteDifference, LectureES, OnePlusOneES,
                         maximize, minimize)
from .bayesopt import BayesOpt, BayesOptConfig
from .gradients import PPO, ActorCritic, Reinforce, TorchCritic

__all__ = ["DMP", "DMPError", "ObstacleAvoidance", "PointMass",
           "GaussianPolicy", "LinearPolicy", "MLPPolicy", "PeriodicFeatures", "SoftmaxPolicy", "StableLinearPolicy",
           "TorchPolicy", "particle_structured", "particle_unstructured",
           "CEM", "CMAES", "FiniteDifference", "LectureES", "OnePlusOneES", "maximize", "minimize",
           "BayesOpt", "BayesOptConfig", "PPO", "ActorCritic", "Reinforce", "TorchCritic"]
