"""The confirmatory study's pilot (plan.md, "Pilot"): is the stop-rule run exactly the
no-frontier-left run cut at the predicted decision, and where does 1.0 m end a run?

    .venv/bin/python docs/results/confirm/pilot.py runs/confirm_pilot \
        > docs/results/confirm/pilot.md

Per pair of runs (same env, method, seed; ``full`` without the rule, ``stop1.0`` with it): the
digests of :func:`cut.digests`, the next message of the full run after the cut (it must be the
cut decision's), the summary of the stop-rule run against the cut's prediction (termination,
time, coverage, decision count), and the coverage and time at the stop beside the full run's.
Exit status 1 if any pair is not exact.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cut import cut_of, digests  # noqa: E402

from recorder import read_log  # noqa: E402

THRESHOLD_M = 1.0


def _logs(root: Path) -> dict[tuple[str, str, int], Path]:
    out = {}
    for path in sorted(root.rglob("run.mcap")):
        log = read_log(path)
        cfg = log.start.config
        env = Path(str(cfg["env_path"])).stem
        out[(env, str(cfg["method"]), int(cfg["seed"]))] = path
    return out


def main(root: Path) -> int:
    full = _logs(root / "full")
    stop = _logs(root / f"stop{THRESHOLD_M}")
    keys = sorted(set(full) & set(stop))
    missing = sorted(set(full) ^ set(stop))
    print(f"# Pilot: frontier-size stop rule at {THRESHOLD_M} m against the cut (seeds 0-2)\n")
    print(f"Root `{root}`; {len(keys)} pairs; unpaired runs: {missing or 'none'}.\n")
    print(
        "| env | method | seed | fires at step | cut t s | rule t s | cut cov | rule cov | "
        "frontier m | full t s | full cov | messages | digests | next msg step | summary |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    bad = 0
    for key in keys:
        a, b = read_log(stop[key]), read_log(full[key])
        cut = cut_of(b, THRESHOLD_M)
        da, db, n, nxt = digests(stop[key], full[key])
        s = a.summary
        assert s is not None and b.summary is not None
        same = da == db
        nxt_ok = (nxt is None) if not cut.fired else (nxt is not None and nxt.step == cut.step)
        if cut.fired:
            summary_ok = (
                s.termination is not None
                and s.termination.value == "frontier_size"
                and s.exploration_time_s == cut.time_s
                and s.coverage == cut.coverage
                and s.decision_steps == cut.step
            )
        else:
            summary_ok = (
                s.exploration_time_s == b.summary.exploration_time_s
                and s.coverage == b.summary.coverage
                and s.decision_steps == b.summary.decision_steps
            )
        ok = same and nxt_ok and summary_ok
        bad += not ok
        env, method, seed = key
        print(
            f"| {env} | {method} | {seed} | {cut.step if cut.fired else 'never'} | "
            f"{cut.time_s:.1f} | {s.exploration_time_s:.1f} | {cut.coverage:.4f} | "
            f"{s.coverage:.4f} | {cut.frontier_m:.1f} | {b.summary.exploration_time_s:.1f} | "
            f"{b.summary.coverage:.4f} | {n} | {'equal' if same else 'DIFFER'} | "
            f"{'ok' if nxt_ok else 'WRONG'} | {'ok' if summary_ok else 'WRONG'} |"
        )
    print(f"\n{len(keys) - bad} of {len(keys)} pairs exact (digest, next message, summary).")
    return 1 if bad or missing else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/confirm_pilot")))
