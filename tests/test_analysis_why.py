"""The second study's analysis (analysis.why, why_load, why_report; issue 28)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from analysis import stats, why
from analysis import why_verdicts as wv
from analysis.why_load import stop_time
from explog.cli import app

runner = CliRunner()
MARGIN = 10.0


def _did_verdict(d: list[float], margin: float = MARGIN) -> tuple[wv.DiD, str]:
    """E and verdict of per-seed effects ``d``, built as four paired series whose
    difference-in-differences is exactly d (M and PI_m at v and at the baseline)."""
    m_base = {k: 100.0 + k for k in range(len(d))}
    r_base = {k: 90.0 + 2 * k for k in range(len(d))}
    r_v = {k: 80.0 + k for k in range(len(d))}
    m_v = {k: r_v[k] + (m_base[k] - r_base[k]) + d[k] for k in range(len(d))}
    did = wv.difference_in_differences(m_v, r_v, m_base, r_base)
    return did, wv.verdict(did.estimate_s, did.ci_low_s, did.ci_high_s, margin)


@pytest.mark.parametrize(
    ("d", "expected"),
    [
        ([20.0, 22.0, 18.0, 21.0, 19.0], wv.SUPPORTS),  # above 0 and beyond the margin
        ([1.0, -2.0, 0.5, 2.0, -1.0], wv.RULED_OUT),  # the whole interval within +-margin
        ([-20.0, -22.0, -18.0, -21.0, -19.0], wv.AGAINST),  # entirely below 0
        ([30.0, -25.0, 2.0, 18.0, -12.0], wv.INCONCLUSIVE),  # straddles 0 and the margin
        ([12.0, 14.0, 6.0, 2.0, 4.0], wv.INCONCLUSIVE),  # above 0, E not beyond the margin
        ([-3.0, -4.0, -2.0, -5.0, -1.0], wv.RULED_OUT),  # below 0 within it: listed first
    ],
)
def test_the_four_verdicts_on_paired_effects(d: list[float], expected: str) -> None:
    did, got = _did_verdict(d)
    assert did.estimate_s == pytest.approx(np.mean(d))
    assert got == expected


def test_margin_edges() -> None:
    # E exactly the margin, interval [margin, margin]: not "exceeds", but within: ruled out.
    assert _did_verdict([MARGIN] * 5)[1] == wv.RULED_OUT
    assert _did_verdict([MARGIN + 1e-9] * 5)[1] == wv.SUPPORTS
    assert wv.verdict(0.0, -MARGIN, MARGIN, MARGIN) == wv.RULED_OUT  # closed interval
    assert wv.verdict(0.0, -MARGIN - 1e-9, MARGIN, MARGIN) == wv.INCONCLUSIVE
    assert wv.verdict(MARGIN, 1e-9, 2 * MARGIN, MARGIN) == wv.INCONCLUSIVE  # E == margin
    assert wv.verdict(MARGIN + 1e-9, 1e-9, 2 * MARGIN, MARGIN) == wv.SUPPORTS
    assert wv.verdict(-1.0, -2.0, -1e-9, 0.5) == wv.AGAINST
    assert wv.verdict(math.nan, math.nan, math.nan, MARGIN) == "no pairs"


def test_did_pairs_only_complete_seeds_and_its_bootstrap_is_seeded() -> None:
    m_v = {0: 10.0, 1: 12.0, 2: 9.0, 3: 30.0}
    r_v = {0: 8.0, 1: 7.0, 2: 9.5}  # seed 3 missing: that pair is dropped
    m_b = {0: 11.0, 1: 11.0, 2: 10.0, 3: 1.0}
    r_b = {0: 10.0, 1: 10.0, 2: 10.0, 3: 1.0}
    did = wv.difference_in_differences(m_v, r_v, m_b, r_b)
    d = np.array([(10 - 8) - (11 - 10), (12 - 7) - (11 - 10), (9 - 9.5) - (10 - 10)])
    assert did.seeds == (0, 1, 2) and did.estimate_s == pytest.approx(d.mean())
    again = wv.difference_in_differences(m_v, r_v, m_b, r_b)
    assert (again.ci_low_s, again.ci_high_s) == (did.ci_low_s, did.ci_high_s)
    assert (did.ci_low_s, did.ci_high_s) == stats.bootstrap_ci(d, seed=0, resamples=10_000)


def _times(rows: list[tuple[str, str, str, int, float]]) -> pl.DataFrame:
    """cell, env, method, seed, total time -> a times frame (t95 = 0.8 x total)."""
    out = []
    for cell, env, method, seed, t in rows:
        base = {"cell": cell, "env": env, "method": method, "seed": seed, "log": "-"}
        for criterion, scale in (("exploration_time_s", 1.0), ("time_to_95_s", 0.8)):
            out.append(
                base | {"criterion": criterion, "t_s": t * scale, "finished": True,
                        "at_end": False}
            )  # fmt: skip
    return pl.DataFrame(out, schema=why.TIMES_SCHEMA)


def _synthetic() -> pl.DataFrame:
    """env1: baseline (I_n fastest), lambda0.5 (PI_m fastest by far), oracle; 10 seeds. Every
    paired difference is distinct in size (ties would send scipy to a slow permutation test)."""
    rows = []
    for k in range(10):
        rows += [
            ("baseline", "env1", "I_n", k, 100.0 + k),
            ("baseline", "env1", "I_m", k, 120.0 + k),
            ("baseline", "env1", "PI_m", k, 110.0 + 1.3 * k),
            ("lambda0.5", "env1", "I_n", k, 100.0 + k),
            ("lambda0.5", "env1", "I_m", k, 120.0 + k),
            ("lambda0.5", "env1", "PI_m", k, 70.0 + 0.5 * k),
            ("oracle", "env1", "PI_m (oracle)", k, 105.0 + 0.9 * k),
            ("oracle", "env1", "PI_v (oracle)", k, 130.0 + 1.2 * k),
        ]
    return _times(rows)


CELLS = [why.cell_named(n) for n in ("baseline", "lambda0.5", "oracle")]


def test_holm_within_the_pair_of_comparisons() -> None:
    tests = why.tests(_synthetic(), CELLS, ["env1"])
    lam = tests.filter(
        (pl.col("cell") == "lambda0.5") & (pl.col("criterion") == "exploration_time_s")
    )
    assert lam["method"].to_list() == ["I_n", "I_m"]
    # 10 pairs all one way: exact two-sided p = 2/1024; Holm over the pair: 2 x that, each.
    assert lam["p_value"].to_list() == pytest.approx([2 / 1024] * 2)
    assert lam["p_holm"].to_list() == pytest.approx([4 / 1024] * 2)
    assert lam["significant"].all() and (lam["test_pairs"] == 10).all()
    oracle = tests.filter(
        (pl.col("cell") == "oracle")
        & (pl.col("reference") == "PI_m (oracle)")
        & (pl.col("criterion") == "exploration_time_s")
    )
    assert oracle["method"].to_list() == ["I_n", "I_m", "PI_m"]
    assert set(oracle["method_cell"]) == {"baseline"}
    fam = dict(zip(oracle["method"], oracle["p_holm"] / oracle["p_value"], strict=True))
    assert fam["PI_m"] == pytest.approx(1.0)  # its own family: uncorrected
    assert fam["I_m"] == pytest.approx(2.0)  # the smaller p of the I_n, I_m pair
    # d = t_other - t_ref: PI_m (oracle) is 4.55 s slower than I_n, 15.45 s faster than I_m.
    d = dict(zip(oracle["method"], oracle["mean_diff_s"], strict=True))
    assert d["I_n"] == pytest.approx(-4.55) and d["I_m"] == pytest.approx(15.45)


def test_missing_seed_drops_its_pair_and_is_counted() -> None:
    times = _synthetic().filter(
        ~((pl.col("cell") == "lambda0.5") & (pl.col("method") == "I_m") & (pl.col("seed") == 4))
    )
    tests = why.tests(times, CELLS, ["env1"])
    row = tests.filter(
        (pl.col("cell") == "lambda0.5")
        & (pl.col("method") == "I_m")
        & (pl.col("criterion") == "exploration_time_s")
    ).row(0, named=True)
    assert (row["reference_seeds"], row["method_seeds"], row["pairs"]) == (10, 9, 9)
    did = wv.did_table(times, CELLS, ["env1"])
    i_m = did.filter((pl.col("cell") == "lambda0.5") & (pl.col("M") == "I_m"))
    assert (i_m["pairs"] == 9).all()


def test_did_table_verdicts_and_headline() -> None:
    times = _synthetic()
    did = wv.did_table(times, CELLS, ["env1"])
    assert set(did["cell"]) == {"lambda0.5", "oracle"}  # no effect of the baseline on itself
    margin = 0.1 * np.mean([100.0 + k for k in range(10)])
    assert did["margin_s"].to_list() == pytest.approx([margin] * did.height)
    lam = did.filter(
        (pl.col("cell") == "lambda0.5") & (pl.col("criterion") == "exploration_time_s")
    )
    # PI_m gains 40 + 0.8 k s against both: E = 43.6 > margin, interval above 0.
    assert lam["effect_s"].to_list() == pytest.approx([43.6, 43.6])
    assert set(lam["verdict"]) == {wv.SUPPORTS}
    oracle = did.filter(
        (pl.col("cell") == "oracle") & (pl.col("criterion") == "exploration_time_s")
    )
    # E = mean(t_PIm,base - t_PIm(oracle)) = mean(5 + 0.4 k) = 6.8 for either M, its
    # interval within [5, 8.6]: inside the margin.
    assert oracle["effect_s"].to_list() == pytest.approx([6.8, 6.8])
    assert set(oracle["verdict"]) == {wv.RULED_OUT}  # interval within the margin
    assert oracle["note"][0] == wv.ORACLE_NOTE
    means = why.means(times)
    head = wv.headline(means, why.tests(times, CELLS, ["env1"]), CELLS, ["env1"])
    by = {(r["cell"], r["reference"], r["criterion"]): r for r in head.iter_rows(named=True)}
    assert by[("lambda0.5", "PI_m", "exploration_time_s")]["headline"]
    base = by[("baseline", "PI_m", "exploration_time_s")]
    assert base["fastest"] == "I_n" and not base["headline"]
    orc = by[("oracle", "PI_m (oracle)", "exploration_time_s")]
    assert orc["fastest"] == "I_n (baseline)" and not orc["reference_fastest"]
    assert wv.fastest({"a": 1.0, "b": 1.0, "c": 2.0}) == ["a", "b"]  # a tie: both


def test_stop_time_between_decisions_from_the_scans() -> None:
    steps_t = np.array([0.0, 10.0, 20.0])
    steps_seen = np.array([50.0, 95.0, 100.0])
    steps_den = np.array([100.0, 100.0, 101.0])
    scans_t = np.arange(0.0, 20.01, 1.0)
    scans_seen = np.minimum(np.linspace(50.0, 100.0, len(scans_t)), 100.0)
    # Step 2 is the first at >= 99%; the first scan after step 1 with seen / 101 >= 0.99.
    got = stop_time(steps_t, steps_seen, steps_den, scans_t, scans_seen)
    first = scans_t[(scans_t > 10.0) & (scans_seen / 101.0 >= 0.99)][0]
    assert got == first and 10.0 < got <= 20.0
    assert stop_time(steps_t, steps_seen * 0.9, steps_den, scans_t, scans_seen) is None


# ---------------------------------------------------------------- end to end, real tiny runs


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """baseline (I_n, I_m) and oracle (PI_m with the ground truth: no network) on the two-room
    plan, seeds 0 and 1; a lambda0.5 folder holding a run at the baseline's lambda (left out);
    an empty periodic3 folder. No network PI_m: the baseline's PI_m is not run."""
    from explog.service import build_config, run_experiment

    plan = Path(__file__).parent / "data" / "two_rooms.json"
    root = tmp_path_factory.mktemp("why") / "runs"
    runs = [("baseline", "I_n", {}), ("baseline", "I_m", {})]
    runs += [("oracle", "PI_m", {"prediction__source": "ground_truth"})]
    for cell, method, extra in runs:
        for seed in (0, 1):
            out = root / cell / "two_rooms" / method / f"seed{seed}"
            run_experiment(build_config(plan, method, seed, **extra), out, rrd=False,
                           background=False)  # fmt: skip
    wrong = root / "lambda0.5" / "two_rooms" / "I_n" / "seed0"
    run_experiment(build_config(plan, "I_n", 0), wrong, rrd=False, background=False)
    (root / "periodic3").mkdir()
    return root


def test_study_command_why_plan_writes_every_file(tiny_study: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    args = ["study", str(tiny_study), "--plan", "why", "--out", str(out), "--envs", "two_rooms"]
    result = runner.invoke(app, [*args, "--cache-dir", str(tmp_path / "cache")])
    assert result.exit_code == 0, result.output
    names = ("means", "tests", "did_verdicts", "headline", "availability", "excluded",
             "provenance", "wall_times")  # fmt: skip
    assert all((out / f"{n}.csv").is_file() for n in names)
    assert not [p for p in out.iterdir() if p.name.endswith(".partial")]
    text = (out / "results.md").read_text()
    assert "## Verdicts" in text and "## Would the paper's headline come out?" in text
    means = pl.read_csv(out / "means.csv")
    assert set(means["cell"]) == {"baseline", "oracle", "stop99"}
    assert (means["n"] == 2).all()
    # The truncated baseline never ends later than the run itself.
    total = means.filter(pl.col("criterion") == "exploration_time_s")
    mean_of = {(r["cell"], r["method"]): r["mean_s"] for r in total.iter_rows(named=True)}
    for m in ("I_n", "I_m"):
        assert mean_of[("stop99", m)] <= mean_of[("baseline", m)]
    tests = pl.read_csv(out / "tests.csv")
    orc = tests.filter(pl.col("reference") == "PI_m (oracle)")
    assert set(orc["method"]) == {"I_n", "I_m", "PI_m"}
    assert orc.filter(pl.col("method") == "PI_m")["pairs"].to_list() == [0, 0]  # not run
    assert orc.filter(pl.col("method") == "I_n")["pairs"].to_list() == [2, 2]
    did = pl.read_csv(out / "did_verdicts.csv")
    assert set(did["cell"]) == {"oracle"}  # the baseline has no PI_m: no stop99 effect either
    assert set(did["verdict"]) == {"no pairs"}
    prov = pl.read_csv(out / "provenance.csv", schema_overrides={"weights_sha256": pl.String})
    assert prov.height == 7 and prov["git_commit"].str.len_chars().min() >= 7
    excluded = pl.read_csv(out / "excluded.csv")
    assert excluded["reason"].to_list() == [
        "logged planner.distance_weight_per_m = 0.05, the cell lambda0.5 is 0.5"
    ]
    wall = pl.read_csv(out / "wall_times.csv")
    assert set(wall["cell"]) == {"baseline", "oracle", "lambda0.5"}
    assert (wall["wall_time_s"] > 0).all()


def test_missing_cells_are_reported_as_not_run(tiny_study: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    args = ["study", str(tiny_study), "--plan", "why", "--out", str(out), "--envs", "two_rooms"]
    assert runner.invoke(app, [*args, "--cache-dir", str(tmp_path / "cache")]).exit_code == 0
    av = pl.read_csv(out / "availability.csv")
    detail = {r["cell"]: (r["status"], r["detail"]) for r in av.iter_rows(named=True)}
    assert set(detail) == {c.name for c in why.CELLS}  # every cell of the plan, each once
    assert detail["lambda1.0"] == ("not run", f"no folder {tiny_study / 'lambda1.0'}")
    assert detail["periodic3"] == ("not run", f"{tiny_study / 'periodic3'} holds no logs")
    assert detail["lambda0.5"][0] == "not run"  # its one run was left out
    assert detail["baseline"] == ("run", "I_n 2, I_m 2, PI_m 0 (not run)")
    assert detail["stop99"][0] == "run"
    text = (out / "results.md").read_text()
    assert f"Not run: no folder {tiny_study / 'lambda1.0'}." in text
    assert "not run" in text.split("#### `baseline`")[1].split("####")[0]  # PI_m's column


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path) -> None:
    (tmp_path / "empty" / "baseline").mkdir(parents=True)
    for root, needle in ((tmp_path / "none", "no study folder"), (tmp_path / "empty", "no logs")):
        args = ["study", str(root), "--plan", "why", "--out", str(tmp_path / "o")]
        result = runner.invoke(app, args)
        assert result.exit_code == 2
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("explog: error: ") and needle in lines[0]
    assert not (tmp_path / "o").exists()
    result = runner.invoke(app, ["study", str(tmp_path), "--plan", "how", "--out", "o"])
    assert result.exit_code == 2 and "--plan: unknown plan 'how'" in result.output
