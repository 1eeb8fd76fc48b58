"""explorer: simulation, mapping, frontier exploration and information metrics.

Produces one :class:`explorer.records.StepRecord` per decision step (and a
:class:`explorer.records.ScanRecord` per 10 Hz scan). Imports no other project package.
"""
