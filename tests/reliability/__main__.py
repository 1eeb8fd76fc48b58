"""``python -m tests.reliability``: the reliability campaign, one command for all of it.

From the repository root (test tooling, not installed with explog)::

    .venv/bin/python -m tests.reliability            # everything (tens of minutes)
    .venv/bin/python -m tests.reliability --ray      # and a Ray sweep stopped and resumed
    .venv/bin/python -m tests.reliability --quick    # the in-process part make test runs

The whole campaign runs both parts: :mod:`tests.reliability.campaign` (damaged copies of a
reference log through ``info``/``verify``/``replay``, kills of real runs and of a writer,
bad-input classes) and :mod:`tests.reliability.hardening` (seeded damaged and spliced copies
of a synthetic log through ``read_log`` and the CLI, every case of
``tests/hardening_cases.py`` in its own process, sweeps stopped by signals and resumed).
``--quick`` runs the hardening part's damaged copies through ``read_log`` and its bad inputs
in-process, as ``tests/test_campaign.py`` does. It prints each part's counts, then the number
of problems (what must be 0), and exits 1 if there is any.
"""

from __future__ import annotations

import argparse
import sys
import time

from tests.reliability.campaign import (
    campaign_problems,
    format_campaign,
    run_bad_inputs,
    run_damage,
    run_kills,
)
from tests.reliability.hardening import run_hardening


def main(argv: list[str] | None = None) -> int:
    doc = (__doc__ or "").split("\n\n")[0]
    parser = argparse.ArgumentParser(prog="python -m tests.reliability", description=doc)
    parser.add_argument(
        "--quick", action="store_true", help="only the in-process part (what make test runs)"
    )
    parser.add_argument("--ray", action="store_true", help="also stop and resume a Ray sweep")
    parser.add_argument("--scale", type=int, default=1, help="damaged copies per class x SCALE")
    args = parser.parse_args(argv)
    if args.quick and args.ray:
        parser.error("--ray stops a sweep, which only the full campaign does; drop --quick")
    t0 = time.perf_counter()
    problems = 0
    if not args.quick:
        print("== reference log: damaged copies through the CLI, kills, bad-input classes")
        damage, kills, bad = run_damage(scale=args.scale), run_kills(), run_bad_inputs()
        print(format_campaign(damage, kills, bad))
        problems += campaign_problems(damage, kills, bad)
        print()
    print("== hardening: damaged and spliced copies, hardening cases, sweep resume")
    lines, hardening = run_hardening(full=not args.quick, ray=args.ray, scale=args.scale)
    print("\n".join(lines))
    problems += hardening
    print(f"campaign: {problems} problems in {time.perf_counter() - t0:.0f} s")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
