"""Training the map-prediction network: data sets built from rollouts, training, Table I.

This package may import the rollout and torch; :mod:`explorer.prediction` (the runtime the
rollout uses) imports nothing of it.

- :mod:`explorer.training.dataset` / :mod:`explorer.training.builder`: crop samples from I_n
  rollouts on generated plans, stored bit-packed with a manifest;
- :mod:`explorer.training.train`: seeded, resumable training;
- :mod:`explorer.training.evaluate`: Table I (accuracy, precision, recall, F1, IoU, latency);
- :mod:`explorer.training.card`: the model card.
"""
