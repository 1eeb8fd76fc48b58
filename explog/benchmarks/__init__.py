"""Every ``explog bench`` section in one place; each module times one layer.

- :mod:`explog.benchmarks.metrics`: the metric kernels against the numpy reference;
- :mod:`explorer.training.latency` (used by Table I too): MC-dropout inference latency;
- :mod:`explog.benchmarks.logging`: recorder overhead and KB per step;
- :mod:`explog.benchmarks.step`: the decision-step time breakdown.
"""
