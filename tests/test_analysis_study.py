"""The sensitivity study's analysis (analysis.study) and Table II beside the paper's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import polars as pl
import pytest

from analysis.aggregate import exploration_table, select_runs
from analysis.frames import RUN_SCHEMA
from analysis.paper import PAPER_TABLE2, rank_agreement, table2_beside_paper
from analysis.study import AXES, axis_frame, cell_table, cell_tests, field_value, verdicts

LAMBDA = next(a for a in AXES if a.name == "lambda")
SIZE = next(a for a in AXES if a.name == "size")


def _run(env: str, method: str, seed: int, t: float, lam: float, status: str = "finished"):
    config = {"env_path": f"{env}.json", "seed": seed, "planner": {"distance_weight_per_m": lam}}
    return {
        "log": f"runs/{env}/{method}/{lam}/seed{seed}.mcap",
        "log_sha256": f"{env}-{method}-{lam}-{seed}",
        "env": env,
        "method": method,
        "seed": seed,
        "status": status,
        "truncated": False,
        "problem": None,
        "score_all": False,
        "metrics": method,
        "config_hash": f"{env}-{method}-{lam}-{seed}",
        "setup_hash": f"setup-{lam}",  # the axis value changes the setup
        "code_version": "v1",
        "weights": "",
        "exploration_time_s": t,
        "end_time_s": t,
        "coverage": 0.999,
        "time_to_90_s": t * 0.5,
        "time_to_95_s": t * 0.7,
        "time_to_99_s": t * 0.9,
        "decision_steps": 10,
        "path_length_m": 20.0,
        "wall_time_s": 1.0,
        "config_json": json.dumps(config, sort_keys=True),
    }


def _study() -> pl.DataFrame:
    rows = []
    for seed in range(10):
        for lam in (0.05, 0.2):
            # lambda 0.05: I_n fastest by 20 s; lambda 0.2: PI_m fastest by 15 s.
            pi_m = 100.0 + seed + (0 if lam == 0.2 else 20)
            rows.append(_run("envA", "PI_m", seed, pi_m, lam))
            rows.append(_run("envA", "I_n", seed, 100.0 + seed + (15 if lam == 0.2 else 0), lam))
            rows.append(_run("envA", "I_v", seed, pi_m + (seed % 3 - 0.5), lam))  # about a tie
    rows.append(_run("envA", "PI_var1", 0, 50.0, 0.05))  # not a study method: left out
    return pl.DataFrame(rows, schema=RUN_SCHEMA)


def test_axis_value_comes_from_the_logged_configuration() -> None:
    text = json.dumps({"planner": {"distance_weight_per_m": 0.1}})
    assert field_value(text, "planner.distance_weight_per_m") == "0.1"
    frame = axis_frame(_study(), LAMBDA, on_warning=lambda _: None)
    assert sorted(set(frame["value"])) == ["0.05", "0.2"]
    assert "PI_var1" not in set(frame["method"])
    assert frame.height == 60


def test_fastest_and_significance_flip_with_the_axis_value() -> None:
    frame = axis_frame(_study(), LAMBDA, on_warning=lambda _: None)
    cells = cell_table(frame)
    tests = cell_tests(frame)
    verdict = verdicts(cells, tests)
    by_value = {r["value"]: r for r in verdict.iter_rows(named=True)}
    assert by_value["0.05"]["fastest"] == "I_n" and not by_value["0.05"]["pi_m_fastest"]
    assert by_value["0.2"]["fastest"] == "PI_m" and by_value["0.2"]["pi_m_fastest"]
    # 10 pairs all one way: exact two-sided p = 2 / 1024, Holm over 2 comparisons.
    assert by_value["0.2"]["pi_m_faster_than"] == "I_n"
    assert by_value["0.05"]["pi_m_slower_than"] == "I_n"
    i_v = tests.filter((pl.col("value") == "0.2") & (pl.col("method") == "I_v")).row(0, named=True)
    assert not i_v["significant"] and i_v["pairs"] == 10
    row = tests.filter((pl.col("value") == "0.2") & (pl.col("method") == "I_n")).row(0, named=True)
    assert row["mean_diff_s"] == pytest.approx(15.0) and row["p_holm"] == pytest.approx(4 / 1024)


def test_another_criterion_compares_that_column() -> None:
    frame = axis_frame(_study(), LAMBDA, on_warning=lambda _: None)
    cells = cell_table(frame, "time_to_95_s")
    pi_m = cells.filter((pl.col("value") == "0.2") & (pl.col("method") == "PI_m"))
    assert pi_m["mean_s"][0] == pytest.approx(0.7 * 104.5)
    tests = cell_tests(frame, "time_to_95_s")
    row = tests.filter((pl.col("value") == "0.2") & (pl.col("method") == "I_n")).row(0, named=True)
    assert row["mean_diff_s"] == pytest.approx(0.7 * 15.0)


def test_capped_runs_are_counted_and_shown_as_not_finished() -> None:
    runs = _study().filter(pl.col("setup_hash") == "setup-0.05")
    runs = runs.with_columns(
        pl.when((pl.col("method") == "I_n") & (pl.col("seed") == 3))
        .then(pl.lit("capped"))
        .otherwise(pl.col("status"))
        .alias("status")
    )
    cells = cell_table(axis_frame(runs, SIZE, on_warning=lambda _: None))
    i_n = cells.filter(pl.col("method") == "I_n").row(0, named=True)
    assert i_n["n"] == 10 and i_n["finished"] == 9


def test_table2_beside_paper_ranks_both() -> None:
    rows = [
        _run("env1", m, s, t + s, 0.05)
        for s in range(3)
        for m, t in (("PI_m", 150.0), ("I_n", 90.0), ("I_v", 120.0))
    ]
    table = exploration_table(select_runs(pl.DataFrame(rows, schema=RUN_SCHEMA)).counted)
    lines = table2_beside_paper(table)
    pi_m = next(ln for ln in lines if "| PI_m |" in ln)
    assert f"**{PAPER_TABLE2['env1']['PI_m'][0]:.1f} (18.3)**" in pi_m  # paper's fastest
    cells = [c.strip() for c in pi_m.strip("|").split("|")]
    assert cells[3] == "1" and cells[5] == "3"  # paper rank 1, ours 3 of 3
    agree = rank_agreement(table).row(0, named=True)
    assert agree["paper_fastest"] == "PI_m" and agree["our_fastest"] == "I_n"
    assert agree["kendall_tau"] == pytest.approx(-1.0)  # exactly reversed


def test_study_command_rejects_an_unknown_axis(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "explog",
            "study",
            str(tmp_path),
            "--out",
            str(tmp_path / "o"),
            "--axes",
            "lambda,colour",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["explog: error: --axes: unknown axis colour"]


def test_study_report_marks_axes_without_runs_as_not_run(tmp_path: Path) -> None:
    from analysis.study import study_report

    (tmp_path / "study").mkdir()
    files = study_report(tmp_path / "study", tmp_path / "out", cache_dir=tmp_path / "cache")
    text = files[0].read_text()
    assert text.count("Not run.") == len(AXES)


def test_study_command_on_real_logs(tmp_path: Path) -> None:
    """End to end on the committed sweep fixture (7 methods x seeds 0-2 on two_rooms, laid out
    as a study's headline folder): the criterion axis and Table II beside the paper's."""
    import shutil

    root = Path(__file__).resolve().parents[1]
    shutil.copytree(root / "datasets/sweep_fixture", tmp_path / "study/headline")
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "explog",
            "study",
            str(tmp_path / "study"),
            "--out",
            str(out),
            "--axes",
            "criterion,lambda",
            "--cache-dir",
            str(tmp_path / "cache"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    text = (out / "sensitivity_results.md").read_text()
    assert "## 1. lambda (planner.distance_weight_per_m)\n\nNot run." in text
    assert "| criterion | time to 99% coverage | - | two_rooms |" in text
    cells = pl.read_csv(out / "sensitivity_criterion_exploration_time_cells.csv")
    assert set(cells["method"]) == {"I_n", "I_v", "I_m", "PI_v", "PI_m"}
    assert (cells["n"] == 3).all()
    assert (out / "sensitivity_criterion_time_to_95.png").is_file()
    assert (out / "sensitivity_criterion_time_to_95.svg").is_file()
    beside = (out / "table2_beside_paper.md").read_text()
    assert "| two_rooms | PI_var1 | - | - |" in beside  # no paper row for this plan
