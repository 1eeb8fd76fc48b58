"""The reliability campaign and its damage helpers: test tooling, not installed with explog.

- :mod:`tests.reliability.damage`: damaged and crafted copies of a log (used by
  ``tests/test_log_integrity.py`` too);
- :mod:`tests.reliability.campaign`: damaged copies of a reference log through
  ``info``/``verify``/``replay``, kills of real runs, every bad-input class, with outcome counts;
- :mod:`tests.reliability.hardening` (issue 26): damaged and spliced copies of a synthetic log,
  the cases of ``tests/hardening_cases.py``, sweeps stopped by signals and resumed.

One command runs both, from the repository root: ``.venv/bin/python -m tests.reliability``
(``--ray``: a Ray sweep too; ``--quick``: the in-process part that ``make test`` runs).
"""
