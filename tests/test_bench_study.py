"""The study benchmark: per-run figures and the headline reproduction's estimate."""

from __future__ import annotations

import pytest

from explog.benchmarks.study import (
    HEADLINE_SEEDS,
    HEADLINE_WORKERS,
    StudyResult,
    StudyRun,
    network_budget,
    run_study,
)
from explog.commands.bench import BenchOptions, run_bench
from explorer.errors import InputError
from explorer.registry import SHIPPED_METRICS as METHODS


def _run(env: str, method: str, *, steps: int, step_s: float, wall_s: float) -> StudyRun:
    return StudyRun(
        env=env,
        method=method,
        score_all=False,
        wall_s=wall_s,
        sim_s=100.0,
        steps=steps,
        step_s=[step_s] * steps,
        cycle_s=[wall_s / steps] * steps,
        cycle_cpu_s=[wall_s / steps] * steps,
        cpu_s=wall_s,
        decide_cpu_s=[step_s] * steps,
        network_step_s=[0.0] * steps,
        frontiers=[3] * steps,
        encoder_s=0.0,
        decoder_s=0.0,
        predicted_frontiers=0,
        cache_hits=None,
        cache_lookups=None,
        status="finished",
    )


def test_headline_estimate_replaces_each_step_by_a_score_all_step() -> None:
    envs = ["envA", "envB", "envC", "envD"]
    runs = [_run(e, m, steps=10, step_s=0.1, wall_s=3.0) for e in envs for m in METHODS]
    calibration = {e: _run(e, "PI_m", steps=4, step_s=0.5, wall_s=4.0) for e in envs}
    result = StudyResult(runs=runs, calibration=calibration)
    # Per run: 3.0 - 10 * 0.1 outside the steps, plus 10 score-all steps of 0.5 s.
    expected = len(runs) * (2.0 + 10 * 0.5) * HEADLINE_SEEDS / HEADLINE_WORKERS
    assert result.headline_estimate_s() == pytest.approx(expected)
    assert result.headline_estimate_s(cpu=True) == pytest.approx(expected)
    assert StudyResult(runs=runs[:-1], calibration=calibration).headline_estimate_s() is None
    text = result.format()
    assert "1.00x  (target <= 3x: met)" in text
    assert f"~{expected / 60:.1f} min from CPU times (target <= 20 min: met)" in text


def test_network_budget_is_what_the_3x_target_leaves_the_network() -> None:
    from dataclasses import replace

    im = _run("envA", "I_m", steps=5, step_s=0.005, wall_s=0.1)  # 20 ms per step
    pim = replace(
        _run("envA", "PI_m", steps=4, step_s=0.2, wall_s=1.0),  # 250 ms per step
        network_step_s=[0.22, 0.21, 0.23, 0.20],
        frontiers=[4, 4, 5, 3],
        encoder_s=0.2,
        decoder_s=0.6,
        predicted_frontiers=16,
    )
    b = network_budget(pim, im)
    assert b is not None
    # outside the network: median of 30, 40, 20, 50 ms = 35 ms; budget 60 - 35 = 25 ms.
    assert b.pim_outside_s == pytest.approx(0.035)
    assert b.budget_step_s == pytest.approx(0.025)
    assert b.budget_per_frontier_s == pytest.approx(0.025 / 4)
    assert b.per_frontier_s == pytest.approx(0.05)
    assert b.over_budget == pytest.approx(8.0)
    assert "8.0x the budget (the encoder alone 2.0x)" in b.format()
    slow = replace(pim, cycle_s=[0.3] * 4)  # 80-100 ms outside the network > 60 ms
    tight = network_budget(slow, im)
    assert tight is not None and tight.over_budget is None
    assert "none left" in tight.format()
    assert network_budget(im, im) is None  # no network ran


def test_study_runs_a_tiny_plan() -> None:
    result = run_study(
        ["tests/data/two_rooms.json"],
        ["I_m", "PI_m"],
        progress=False,
        time_cap_s=15.0,
        models=("cpu", "fast"),
    )
    by = {r.label: r for r in result.runs}
    assert set(by) == {"I_m", "PI_m", "PI_m (fast)"}
    assert by["PI_m (fast)"].model == "fast" and by["PI_m (fast)"].predicted_frontiers > 0
    text = result.format()
    assert "3x target per plan, side by side" in text
    assert set(result.ratios("two_rooms")) == {"cpu", "fast"}
    for r in [*result.runs, *result.calibration.values()]:
        assert r.steps == len(r.cycle_s) == len(r.step_s) > 0
        assert sum(r.cycle_s) <= r.wall_s + 1e-9
        assert sum(r.cycle_cpu_s) <= r.cpu_s + 1e-9
        assert len(r.decide_cpu_s) == r.steps and 0.0 <= sum(r.decide_cpu_s) <= r.cpu_s
        assert all(c >= s for c, s in zip(r.cycle_s, r.step_s, strict=True))
    assert by["I_m"].network_s == 0.0 and by["PI_m"].network_s > 0.0
    assert by["I_m"].predicted_frontiers == 0
    pim = by["PI_m"]
    assert pim.predicted_frontiers == sum(pim.frontiers) > 0
    assert 0.0 < pim.encoder_s + pim.decoder_s <= pim.network_s
    assert "network budget of the 3x target" in result.format()
    assert result.calibration["two_rooms"].score_all
    assert "PI_m / I_m median decision step" in result.format()


def test_bench_rejects_unknown_subsets() -> None:
    with pytest.raises(InputError, match="unknown method"):
        run_bench("study", BenchOptions(methods=("I_x",)))
    with pytest.raises(InputError, match="floor plan not found"):
        run_bench("study", BenchOptions(envs=("nope.json",)))
