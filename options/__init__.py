"""Options: transitions, value estimators, options and their execution, learners, models, graph."""

from .core.transition import Transition

__all__ = ["Transition"]

from .core.values import (
    TD0,
    Linear,
    MonteCarlo,
    NStepTD,
    Tabular,
    TDLambda,
    discounted_returns,
    load_estimator,
)

__all__ += ["Tabular", "Linear", "MonteCarlo", "TD0", "NStepTD", "TDLambda", "discounted_returns", "load_estimator"]
