"""The cart-pole family: PILCO's swing-up of :mod:`worlds.cartpole_swingup`, learned from a handful of trials.

:mod:`~skillworks.tasks.cartpole.model` holds the GP dynamics model on state changes with
``sin θ``/``cos θ`` inputs and the particle estimate of a controller's expected cost under the
model's uncertainty; :mod:`~skillworks.tasks.cartpole.trials` the trial loop (a random trial,
then iLQR on the GP with time-varying feedback) and its held-out success rule.
"""
