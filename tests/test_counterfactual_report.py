"""The counterfactual report's arithmetic (explog/counterfactual.py), on hand-made rows: which
decisions --steps selects, and the share of the gap between two methods that a takeover at a
coverage recovers (docs/method.md section 9.6)."""

from __future__ import annotations

import pytest

from explog.counterfactual import (
    Row,
    decisions_that_mattered,
    gap_shares,
    parse_steps,
    pooled_gap_shares,
)
from explorer.errors import InputError


def test_steps_mix_coverage_terms_and_indices() -> None:
    cov = [0.5, 0.88, 0.91, 0.93, 0.96, 0.995, 1.0]
    assert parse_steps("all", 6, cov) == [0, 1, 2, 3, 4, 5]
    assert parse_steps("cov>=0.9", 6, cov) == [2]
    assert parse_steps("cov>=0.9,cov>=0.95,cov>=0.99", 6, cov) == [2, 4, 5]
    assert parse_steps("cov>=0.9,0,cov>=0.92", 6, cov) == [0, 2, 3]
    assert parse_steps("cov>=0.999", 6, cov) == []  # step 6 has no goal: not a decision
    with pytest.raises(InputError):
        parse_steps("cov>=x", 6, cov)
    with pytest.raises(InputError):
        parse_steps("1,two", 6, cov)
    assert parse_steps("cov>=0,cov>=1", 6, cov) == [0]  # 1.0 first at step 6: not a decision
    assert parse_steps(" 3 , 1 ", 6, cov) == [1, 3]
    # Strict: what used to pass silently (and write a report) is refused in one line.
    for bad in ("", " ", "cov>=2", "cov>=nan", "cov>=-1", "cov>=inf", "-1", "+1", "1,1",
                "cov>=0.9,cov>=0.90", "1,,2", "1,", "all,1", "\u00b2"):  # fmt: skip
        with pytest.raises(InputError, match="--steps") as refused:
            parse_steps(bad, 6, cov)
        assert "\n" not in str(refused.value), bad


def _row(seed: int, own: str, metric: str, step: int, cov: float, parent: float,
         branch: float | None, first: str = "") -> Row:  # fmt: skip
    return Row(
        log=f"{own}/seed{seed}", env="env2", seed=seed, own=own, step=step, coverage=cov,
        sim_time_s=10.0 * step, metric=metric, mode="takeover", parent_time_s=parent,
        branch_time_s=branch, cost_s=None if branch is None else branch - parent,
        cost_95_s=None, floor_s=None, status="finished", view="", first_above=first,
    )  # fmt: skip


def test_takeover_share_is_of_the_gap_to_the_partner_run() -> None:
    rows = [
        # PI_m seed 0 (240 s) against I_n seed 0 (200 s): I_n from 90% finishes at 220 s
        _row(0, "PI_m", "I_n", 17, 0.956, 240.0, 220.0, "90%,95%"),
        # I_n seed 0 taken over by PI_m at 90%: 210 s
        _row(0, "I_n", "PI_m", 30, 0.91, 200.0, 210.0, "90%"),
        # PI_m seed 1 (250 s), I_n seed 1 absent: no share for that run
        _row(1, "PI_m", "I_n", 12, 0.93, 250.0, 230.0, "90%"),
    ]
    shares = {(log, thr): share for log, _m, thr, share, _b in gap_shares(rows)}
    assert shares[("PI_m/seed0", "90%")] == pytest.approx(0.5)  # 20 s of a 40 s gap
    assert shares[("PI_m/seed0", "95%")] == pytest.approx(0.5)
    assert shares[("I_n/seed0", "90%")] == pytest.approx(0.25)  # -10 s of a -40 s gap
    assert ("I_n/seed0", "95%") not in shares  # no takeover at 95% was run
    assert ("PI_m/seed1", "90%") not in shares  # no partner
    pooled = {(p[1], p[3]): p for p in pooled_gap_shares(rows)}
    env, own, m, thr, n, a, b, c, share = pooled[("PI_m", "90%")]
    assert (n, a, b, c) == (1, 240.0, 200.0, 220.0)
    assert share == pytest.approx(0.5)


def test_a_step_that_is_not_the_first_at_a_coverage_gives_no_share() -> None:
    # step 20 lies above 95% but was not the run's first decision there (first_above empty)
    rows = [
        _row(0, "PI_m", "I_n", 20, 0.97, 240.0, 230.0),
        _row(0, "I_n", "PI_m", 30, 0.91, 200.0, 210.0, "90%"),
    ]
    assert [s for s in gap_shares(rows) if s[0] == "PI_m/seed0"] == []
    assert [p for p in pooled_gap_shares(rows) if p[1] == "PI_m"] == []


def test_the_report_names_the_costliest_decisions_and_the_largest_savings() -> None:
    rows = [
        _row(0, "PI_m", "I_n", k, 0.1 * k, 200.0, 200.0 + d)
        for k, d in enumerate([5.0, -30.0, 0.0, 12.0, -2.0, 40.0, -8.0, 1.0])
    ] + [_row(0, "PI_m", "I_n", 9, 0.95, 200.0, None)]  # a branch without a cost
    costliest, savings = decisions_that_mattered(rows, "PI_m/seed0")
    assert [r.step for r in costliest] == [5, 3, 0]  # +40, +12, +5
    assert [r.step for r in savings] == [1, 6, 4]  # -30, -8, -2
    assert decisions_that_mattered(rows, "I_n/seed0") == ([], [])
