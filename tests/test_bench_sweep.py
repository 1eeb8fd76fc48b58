"""The sweep benchmark (``explog bench --only sweep``): start-up apart from the runs, runs/s,
the 2 / 1 worker ratio per executor against its target, machine, load and CPU time.

The real figure (:data:`explog.benchmarks.sweep.FULL`, a few minutes) is not run here: these
tests run the short version on a tiny plan. The pool's pass runs in ``make test``; the whole
section with local Ray too is marked ``ray_slow`` (``make test`` skips it; run it with
``.venv/bin/python -m pytest -m ray_slow tests/test_bench_sweep.py``).
"""

from __future__ import annotations

import re

import pytest

from explog.benchmarks.sweep import (
    FULL,
    SHORT,
    TARGET,
    SweepScaling,
    SweepTiming,
    format_sweep_scaling,
    sweep_scaling,
)
from explog.commands.bench import BenchOptions, run_bench


def _timing(executor: str, workers: int, runs_s: float) -> SweepTiming:
    return SweepTiming(executor, workers, 8, runs_s, 3.0, 2.0 if executor == "ray" else 0.0)


def test_the_ratio_is_judged_against_the_target_per_executor() -> None:
    timings = [
        _timing("local", 1, 80.0),
        _timing("local", 2, 42.0),  # 1.90x
        _timing("ray", 1, 80.0),
        _timing("ray", 2, 50.0),  # 1.60x
    ]
    result = SweepScaling(FULL, timings, "cpu, 2 CPUs", (0.1, 0.1, 0.1), (1.9, 1.0, 0.5), 2.0, 9.0)
    text = format_sweep_scaling(result)
    assert f"process pool: 2 workers / 1 worker = 1.90x runs/s (target >= {TARGET}x" in text
    assert "1.90x runs/s (target >= 1.7x on two cores: met)" in text
    assert "local Ray: 2 workers / 1 worker = 1.60x runs/s" in text
    assert "1.60x runs/s (target >= 1.7x on two cores: NOT met)" in text
    assert "env2, PI_m, I_m x seeds 0-3 (8 runs)" in text
    assert "load average at start: 0.10 / 0.10 / 0.10" in text
    assert "load average at end: 1.90" in text
    assert "not valid" not in text and "short version" not in text  # quiet at the start
    busy = SweepScaling(FULL, timings, "cpu", (5.0, 5.0, 5.0), (5.0, 5.0, 5.0), 2.0, 9.0)
    assert "not valid as scaling figures" in format_sweep_scaling(busy)


def _check_block(text: str, executors: tuple[str, ...]) -> None:
    assert text.startswith("machine: ")
    assert re.search(r"^load average at start: [\d.]+ / [\d.]+ / [\d.]+", text, re.M)
    assert re.search(r"^load average at end: [\d.]+", text, re.M)
    assert "env1, I_n x seeds 0-1 (2 runs), time cap 5 s simulated" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "executor" not in ln]
    names = {"local": "process pool", "ray": "local Ray"}
    assert [r.split(" | ")[:2] for r in rows] == [
        [f"| {names[e]}", str(w)] for e in executors for w in (1, 2)
    ]
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) == 9 and all(c == "-" or float(c) >= 0 for c in cells[2:]), row
    for e in executors:
        assert re.search(
            rf"^{names[e]}: 2 workers / 1 worker = [\d.]+x runs/s \(target >= 1.7x on two "
            r"cores: (met|NOT met)\)$",
            text,
            re.M,
        ), text
    assert re.search(r"^CPU time: runs [\d.]+ s, worker warm-ups [\d.]+ s", text, re.M)
    assert "short version" in text


def test_short_sweep_bench_on_the_process_pool() -> None:
    result = sweep_scaling(SHORT, executors=("local",))
    assert [(t.executor, t.workers, t.runs) for t in result.timings] == [
        ("local", 1, 2),
        ("local", 2, 2),
    ]
    for t in result.timings:
        assert t.runs_s > 0 and t.worker_startup_s > 0 and t.warmup_cpu_s > 0
        assert t.total_s >= t.worker_startup_s + t.runs_s - 0.5
    _check_block(result.format(), ("local",))


@pytest.mark.ray_slow
def test_short_sweep_section_with_both_executors(capsys, monkeypatch) -> None:
    pytest.importorskip("ray")
    monkeypatch.setenv("EXPLOG_BENCH_SHORT", "1")
    assert run_bench("sweep", BenchOptions()) == ["sweep"]
    out = capsys.readouterr().out
    block = out.split("\n", 1)[1]  # after the "== sweep: ..." heading
    _check_block(block[block.index("machine: ") :], ("local", "ray"))
