"""Summarise the why-study's counterfactual takeovers (docs/results/why/run_counterfactual.sh).

For each cell and environment: over the seeds, the mean total time of PI_m's and the other
method's own runs, the mean gap (other - PI_m), and the mean total time of each takeover branch
(PI_m's runs finished by the other method from the first decision at >= 90% coverage, and the
other's runs finished by PI_m). The share of the gap that arises after 90% coverage is
estimated from both directions: (mean change when PI_m's runs are finished by the other method)
and (minus the mean change when the other's runs are finished by PI_m), each over the gap.

    .venv/bin/python docs/results/why/counterfactual_summary.py runs/why_counterfactual > OUT.md
"""

from __future__ import annotations

import sys
from pathlib import Path

import polars as pl


def summarise(root: Path) -> str:
    lines = [
        "| cell | env | other | seeds | PI_m own | other own | gap (other - PI_m) | "
        "PI_m then other | other then PI_m | share of the gap after 90% (PI_m runs; other runs) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for pim in sorted(root.glob("*/*/PI_m_then_*/counterfactual.csv")):
        cell, env = pim.parts[-4], pim.parts[-3]
        other = pim.parent.name.removeprefix("PI_m_then_")
        oth = pim.parent.parent / f"{other}_then_PI_m" / "counterfactual.csv"
        a = pl.read_csv(pim)
        b = pl.read_csv(oth)
        seeds = sorted(set(a["seed"]) & set(b["seed"]))
        if not seeds:
            lines.append(
                f"| `{cell}` | {env} | {other} | 0 | - | - | - | - | - | not computed: of seeds "
                f"0-4, {a.height} PI_m and {b.height} {other} runs reach 90% coverage at a "
                "decision, none of the same seed |"
            )
            continue
        a = a.filter(pl.col("seed").is_in(seeds)).sort("seed")
        b = b.filter(pl.col("seed").is_in(seeds)).sort("seed")
        pim_own = a["parent_time_s"].mean()
        oth_own = b["parent_time_s"].mean()
        gap = oth_own - pim_own
        pim_then = a["branch_time_s"].mean()
        oth_then = b["branch_time_s"].mean()
        share_a = (pim_then - pim_own) / gap if gap else float("nan")
        share_b = (oth_own - oth_then) / gap if gap else float("nan")
        lines.append(
            f"| `{cell}` | {env} | {other} | {len(seeds)} | {pim_own:.1f} | {oth_own:.1f} | "
            f"{gap:+.1f} | {pim_then:.1f} | {oth_then:.1f} | {share_a:+.2f}; {share_b:+.2f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(summarise(Path(sys.argv[1])))
