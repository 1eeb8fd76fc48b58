"""The confirmatory study's analysis (plan.md): provenance, Table II per cell and stop rule,
the primary verdicts, the secondary analyses, Fig. 5 per cell.

    .venv/bin/python docs/results/confirm/analyse.py runs/confirm [--out docs/results/confirm]

Reads every ``run.mcap`` under ``ROOT/<cell>/`` once (facts cached by log sha256 under
``ROOT/.facts/``), derives the frontier-size arm by the cut (``cut.py``), and writes into
``--out`` only the files it names (provenance.csv, runs.csv, table2_*.{md,csv,tex},
tests.csv, verdicts.md, lambda_effect.csv, kendall.csv, fig5_*.png, results.md).

The statistics are the plan's: the exact two-sided Wilcoxon signed-rank test by enumeration of
all 2^n sign assignments of the midranks of the non-zero paired differences (exact also with
ties), Holm over the six comparisons of a stop rule and environment, percentile bootstrap
intervals (10,000 resamples of the seeds, numpy generator seed 0), Kendall's tau-b (scipy).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
from scipy.stats import kendalltau, rankdata

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from cut import cut_of  # noqa: E402

from analysis.figures import plot_coverage, save_figure  # noqa: E402
from analysis.paper import PAPER_TABLE2  # noqa: E402
from analysis.provenance import recorded_facts  # noqa: E402
from analysis.stats import holm  # noqa: E402
from explorer.io import atomic_write, sha256_file  # noqa: E402
from recorder import read_log  # noqa: E402

METHODS = ("I_n", "I_v", "I_m", "PI_v", "PI_var1", "PI_var2", "PI_m")
OTHERS = METHODS[:-1]
ENVS = ("env1", "env2", "env3", "env4")
SEEDS = tuple(range(10, 30))
THRESHOLD_M = 1.0
RULES = ("no_frontier", "stop1.0")
RULE_TEXT = {"no_frontier": "no frontier left", "stop1.0": "frontier size 1.0 m"}
CELLS = {"lambda0.5": 0.5, "control": 0.05}
CELL_TEXT = {"lambda0.5": "lambda 0.5 per m", "control": "lambda 0.05 per m (control)"}
ALPHA = 0.05
LEVEL = 0.99
FACTS_VERSION = "1"
GRID_S = 1.0


def _first_reach(times: np.ndarray, cover: np.ndarray, level: float) -> float | None:
    hit = np.flatnonzero(cover >= level)
    return float(times[hit[0]]) if len(hit) else None


def facts_of(path: Path, cache: Path) -> dict[str, Any]:
    """Everything the analysis needs of one log, cached by its content."""
    sha = sha256_file(path)
    file = cache / f"v{FACTS_VERSION}" / f"{sha}.json"
    try:
        cached: dict[str, Any] = json.loads(file.read_text())
        return cached
    except (OSError, ValueError):
        pass
    log = read_log(path)
    cfg = log.start.config
    rec = recorded_facts(log)
    s = log.summary
    # Coverage over simulated time: every scan and every decision's map (both logged).
    pts = sorted(
        [(sc.sim_time_s, sc.coverage) for sc in log.scans]
        + [(st.sim_time_s, st.coverage) for st in log.steps]
    )
    t = np.array([p[0] for p in pts], np.float64)
    c = np.array([p[1] for p in pts], np.float64)
    cut = cut_of(log, THRESHOLD_M)
    facts = {
        "log_sha256": sha,
        "env": Path(str(cfg["env_path"])).stem,
        "method": str(cfg["method"]),
        "seed": int(cfg["seed"]),
        "lambda_per_m": float(cfg["planner"]["distance_weight_per_m"]),
        "status": str(log.status),
        "complete": bool(log.complete),
        "total_s": None if s is None else float(s.exploration_time_s),
        "coverage_end": None if s is None else float(s.coverage),
        "path_m": None if s is None else float(s.path_length_m),
        "wall_time_s": None if s is None else float(s.wall_time_s),
        "t99_s": _first_reach(t, c, LEVEL),
        "cut_fired": cut.fired,
        "cut_step": cut.step,
        "cut_s": cut.time_s,
        "cut_coverage": cut.coverage,
        "cut_t99_s": _first_reach(t[t <= cut.time_s], c[t <= cut.time_s], LEVEL),
        "git_commit": str(rec.get("git_commit", "")),
        "source_sha256": str(rec.get("source_sha256", "")),
        "weights_sha256": str(rec.get("weights_sha256", "") or ""),
        "curve_t": t.tolist(),
        "curve_c": c.tolist(),
    }
    atomic_write(file, json.dumps(facts, sort_keys=True))
    return facts


def load(root: Path) -> tuple[pl.DataFrame, dict[tuple[str, str, str, int], dict[str, Any]]]:
    """The provenance frame (one row per log found) and the facts of the runs counted."""
    cache = root / ".facts"
    rows, used = [], {}
    for cell in CELLS:
        for path in sorted((root / cell).rglob("run.mcap")):
            f = facts_of(path, cache)
            rows.append({"cell": cell, "log": str(path.relative_to(root)), **f})
    prov = pl.DataFrame(
        [{k: v for k, v in r.items() if not k.startswith("curve_")} for r in rows],
        infer_schema_length=None,
    )
    sources = prov["source_sha256"].value_counts().sort("count", descending=True)
    main_source = sources["source_sha256"][0] if len(sources) else ""
    flags = []
    for r in rows:
        want = CELLS[r["cell"]]
        ok = (
            r["complete"]
            and r["source_sha256"] == main_source
            and math.isclose(r["lambda_per_m"], want)
            and r["seed"] in SEEDS
            and r["env"] in ENVS
        )
        flags.append(bool(ok))
        if ok:
            used[(r["cell"], r["env"], r["method"], r["seed"])] = r
    prov = prov.with_columns(pl.Series("used", flags))
    return prov, used


def endpoint(f: dict[str, Any], rule: str, kind: str) -> float | None:
    """A run's value on an endpoint: total time or time to 99%, under a stop rule."""
    if kind == "total":
        return float(f["total_s"]) if rule == "no_frontier" else float(f["cut_s"])
    t = f["t99_s"] if rule == "no_frontier" else f["cut_t99_s"]
    if t is None and rule == "no_frontier":
        return float(f["total_s"])  # never reached: its end time (listed)
    return None if t is None else float(t)


def runs_of(
    used: dict[tuple[str, str, str, int], dict[str, Any]], cell: str, env: str, method: str
) -> dict[int, dict[str, Any]]:
    """I_n runs once (lambda 0.5 cell) and serves both lambdas."""
    source = "lambda0.5" if method == "I_n" else cell
    return {s: f for (c, e, m, s), f in used.items() if (c, e, m) == (source, env, method)}


def methods_of(cell: str) -> tuple[str, ...]:
    return METHODS if cell == "lambda0.5" else ("I_n", "I_m", "PI_m")


def exact_wilcoxon(d: np.ndarray) -> tuple[float, float, int]:
    """(W+, exact two-sided p, pairs used): sign-flip enumeration of the midranks of the
    non-zero differences; p = 1 when none is non-zero."""
    d = d[d != 0]
    n = len(d)
    if n == 0:
        return 0.0, 1.0, 0
    r = rankdata(np.abs(d))
    w = float(r[d > 0].sum())
    total = r.sum()
    signs = ((np.arange(2**n)[:, None] >> np.arange(n)) & 1).astype(np.float64)
    dist = signs @ r
    centre = total / 2.0
    dev = abs(w - centre)
    p = float(np.mean(np.abs(dist - centre) >= dev - 1e-9))
    return w, min(1.0, p), n


def bootstrap(values: np.ndarray, rng: np.random.Generator, n: int = 10_000) -> tuple[float, float]:
    idx = rng.integers(0, len(values), size=(n, len(values)))
    means = values[idx].mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def paired(
    used: dict[tuple[str, str, str, int], dict[str, Any]],
    cell: str,
    env: str,
    a: str,
    b: str,
    rule: str,
    kind: str,
) -> tuple[list[int], np.ndarray, np.ndarray]:
    ra, rb = runs_of(used, cell, env, a), runs_of(used, cell, env, b)
    seeds = [s for s in SEEDS if s in ra and s in rb]
    va = [endpoint(ra[s], rule, kind) for s in seeds]
    vb = [endpoint(rb[s], rule, kind) for s in seeds]
    keep = [i for i in range(len(seeds)) if va[i] is not None and vb[i] is not None]
    return (
        [seeds[i] for i in keep],
        np.array([va[i] for i in keep], np.float64),
        np.array([vb[i] for i in keep], np.float64),
    )


def summary_rows(used: dict[tuple[str, str, str, int], dict[str, Any]]) -> pl.DataFrame:
    rows = []
    for cell, rule, kind, env in product(CELLS, RULES, ("total", "t99"), ENVS):
        for m in methods_of(cell):
            runs = runs_of(used, cell, env, m)
            vals = [endpoint(f, rule, kind) for f in runs.values()]
            got = np.array([v for v in vals if v is not None], np.float64)
            finished = sum(f["status"] == "finished" for f in runs.values())
            if kind == "t99" and rule == "no_frontier":
                flagged = sum(f["t99_s"] is None for f in runs.values())
            elif kind == "t99":
                flagged = sum(f["cut_t99_s"] is None for f in runs.values())
            else:
                flagged = len(runs) - finished
            cover = [
                f["coverage_end"] if rule == "no_frontier" else f["cut_coverage"]
                for f in runs.values()
            ]
            rows.append(
                {
                    "cell": cell,
                    "rule": rule,
                    "endpoint": kind,
                    "env": env,
                    "method": m,
                    "n": len(runs),
                    "n_values": len(got),
                    "finished": finished,
                    "flagged": flagged,
                    "mean_s": float(got.mean()) if len(got) else None,
                    "std_s": float(got.std(ddof=1)) if len(got) > 1 else None,
                    "coverage_mean": float(np.mean(cover)) if cover else None,
                    "coverage_min": float(np.min(cover)) if cover else None,
                }
            )
    return pl.DataFrame(rows, infer_schema_length=None)


def tests_rows(used: dict[tuple[str, str, str, int], dict[str, Any]]) -> pl.DataFrame:
    rows = []
    for cell, rule, kind, env in product(CELLS, RULES, ("total", "t99"), ENVS):
        if kind == "t99" and rule != "no_frontier":
            continue  # the plan tests time to 99% on the no-frontier-left arm only
        others = [m for m in methods_of(cell) if m != "PI_m"]
        block = []
        for m in others:
            seeds, t_other, t_pim = paired(used, cell, env, m, "PI_m", rule, kind)
            d = t_other - t_pim
            w, p, pairs = exact_wilcoxon(d)
            block.append(
                {
                    "cell": cell,
                    "rule": rule,
                    "endpoint": kind,
                    "env": env,
                    "other": m,
                    "n": len(seeds),
                    "pairs_used": pairs,
                    "pim_wins": int(np.sum(d > 0)),
                    "mean_d_s": float(d.mean()) if len(d) else None,
                    "W_plus": w,
                    "p": p,
                }
            )
        adj = holm([r["p"] for r in block])
        role = (
            "exploratory"
            if cell != "lambda0.5"
            else ("primary" if kind == "total" else "secondary")
        )
        for r, q in zip(block, adj, strict=True):
            r["role"] = role
            r["p_holm"] = q
            r["significant"] = bool(q < ALPHA and (r["mean_d_s"] or 0.0) > 0)
        rows += block
    return pl.DataFrame(rows, infer_schema_length=None)


def verdicts(summary: pl.DataFrame, tests: pl.DataFrame) -> pl.DataFrame:
    rows = []
    for cell, rule, kind, env in product(("lambda0.5",), RULES, ("total", "t99"), ENVS):
        if kind == "t99" and rule != "no_frontier":
            continue
        s = summary.filter(
            (pl.col("cell") == cell)
            & (pl.col("rule") == rule)
            & (pl.col("endpoint") == kind)
            & (pl.col("env") == env)
        )
        if s.is_empty() or s["mean_s"].null_count():
            continue
        best = s.sort("mean_s")["method"][0]
        t = tests.filter(
            (pl.col("cell") == cell)
            & (pl.col("rule") == rule)
            & (pl.col("endpoint") == kind)
            & (pl.col("env") == env)
        )
        n_sig = int(t["significant"].sum())
        rows.append(
            {
                "cell": cell,
                "rule": rule,
                "endpoint": kind,
                "env": env,
                "fastest": best,
                "pim_lowest": best == "PI_m",
                "pim_significant_vs": n_sig,
                "of": len(t),
                "holds": bool(best == "PI_m" and n_sig == len(t)),
            }
        )
    return pl.DataFrame(rows)


def kendall_rows(summary: pl.DataFrame) -> pl.DataFrame:
    rows = []
    for rule, env in product(RULES, ENVS):
        s = summary.filter(
            (pl.col("cell") == "lambda0.5")
            & (pl.col("rule") == rule)
            & (pl.col("endpoint") == "total")
            & (pl.col("env") == env)
        )
        ours = {r["method"]: r["mean_s"] for r in s.iter_rows(named=True)}
        paper = {m: PAPER_TABLE2[env][m][0] for m in METHODS}
        tau = kendalltau([ours[m] for m in METHODS], [paper[m] for m in METHODS]).statistic
        rows.append({"cell": "lambda0.5", "rule": rule, "env": env, "kendall_tau_b": float(tau)})
    return pl.DataFrame(rows)


def lambda_effect(used: dict[tuple[str, str, str, int], dict[str, Any]]) -> pl.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for rule, env in product(RULES, ENVS):
        n_runs = runs_of(used, "lambda0.5", env, "I_n")
        n_vals = [endpoint(f, rule, "total") for f in n_runs.values()]
        if not n_vals:
            continue
        margin = 0.1 * float(np.mean([v for v in n_vals if v is not None]))
        for m in ("I_m", "I_n"):
            s05, o05, p05 = paired(used, "lambda0.5", env, m, "PI_m", rule, "total")
            s005, o005, p005 = paired(used, "control", env, m, "PI_m", rule, "total")
            common = sorted(set(s05) & set(s005))
            a = {s: o - p for s, o, p in zip(s05, o05, p05, strict=True)}
            b = {s: o - p for s, o, p in zip(s005, o005, p005, strict=True)}
            e = np.array([a[s] - b[s] for s in common], np.float64)
            if not len(e):
                continue  # a cell not run (yet)
            lo, hi = bootstrap(e, rng)
            mean = float(e.mean())
            if lo > 0 and mean > margin:
                verdict = "supports"
            elif lo >= -margin and hi <= margin:
                verdict = "ruled out"
            elif hi < 0:
                verdict = "against"
            else:
                verdict = "inconclusive"
            rows.append(
                {
                    "rule": rule,
                    "env": env,
                    "against": m,
                    "n": len(common),
                    "E_s": mean,
                    "ci_lo_s": lo,
                    "ci_hi_s": hi,
                    "margin_s": margin,
                    "verdict": verdict,
                }
            )
    return pl.DataFrame(rows)


def table2(summary: pl.DataFrame, cell: str, rule: str) -> tuple[str, str, pl.DataFrame]:
    """The paper's layout: per environment the methods in the paper's order (PI_m first), ours
    mean (std) beside the paper's, k/n finished; bold = lowest mean of ours."""
    order = ("PI_m", "PI_v", "PI_var1", "PI_var2", "I_m", "I_v", "I_n")
    s = summary.filter(
        (pl.col("cell") == cell) & (pl.col("rule") == rule) & (pl.col("endpoint") == "total")
    )
    data = []
    md = [
        f"Table II, {CELL_TEXT[cell]}, stop rule: {RULE_TEXT[rule]}. Total exploration time "
        "[simulated s], mean (sample std) over seeds 10-29; k/n finished; the paper's Table II "
        "beside. Bold: our lowest mean per environment.",
        "",
        "| Env | method | ours [s] | k/n | coverage at end (mean, min) | paper [s] |",
        "|---|---|---|---|---|---|",
    ]
    tex = [
        "\\begin{table}[t]",
        "\\centering",
        f"\\caption{{Exploration time [s], {CELL_TEXT[cell]}, stop: {RULE_TEXT[rule]}; "
        "ours over seeds 10-29 beside the paper's}",
        "\\begin{tabular}{c|c c c}",
        "\\hline",
        "Env & method & ours & paper \\\\",
        "\\hline",
    ]
    for env in ENVS:
        e = s.filter(pl.col("env") == env)
        rows = {r["method"]: r for r in e.iter_rows(named=True)}
        present = [m for m in order if m in rows and rows[m]["mean_s"] is not None]
        if not present:
            continue
        best = min(present, key=lambda m: rows[m]["mean_s"])
        for i, m in enumerate(present):
            r = rows[m]
            pm, ps = PAPER_TABLE2[env][m]
            ours = f"{r['mean_s']:.2f} ({r['std_s']:.2f})"
            ours_md = f"**{ours}**" if m == best else ours
            ours_tex = f"\\textbf{{{r['mean_s']:.2f}}} ({r['std_s']:.2f})" if m == best else ours
            md.append(
                f"| {env if i == 0 else ''} | {m} | {ours_md} | {r['finished']}/{r['n']} | "
                f"{r['coverage_mean']:.4f}, {r['coverage_min']:.4f} | {pm:.2f} ({ps:.2f}) |"
            )
            label = {
                "PI_var1": "$PI_{var1}$",
                "PI_var2": "$PI_{var2}$",
            }.get(m, f"${m}$")
            tex.append(
                f"{env[-1] if i == 0 else ''} & {label} & {ours_tex} & {pm:.2f} ({ps:.2f}) \\\\"
            )
            data.append(
                {
                    "cell": cell,
                    "rule": rule,
                    "env": env,
                    "method": m,
                    "mean_s": r["mean_s"],
                    "std_s": r["std_s"],
                    "finished": r["finished"],
                    "n": r["n"],
                    "coverage_mean": r["coverage_mean"],
                    "coverage_min": r["coverage_min"],
                    "paper_mean_s": pm,
                    "paper_std_s": ps,
                }
            )
        tex.append("\\hline")
    tex += ["\\end{tabular}", "\\end{table}"]
    return "\n".join(md) + "\n", "\n".join(tex) + "\n", pl.DataFrame(data)


def curves(
    used: dict[tuple[str, str, str, int], dict[str, Any]], cell: str, rule: str
) -> pl.DataFrame:
    """Mean coverage over time per env and method (a run that has ended holds its last
    coverage), under the stop rule (the frontier-size arm ends at the cut)."""
    out = []
    for env in ENVS:
        runs = {m: runs_of(used, cell, env, m) for m in methods_of(cell)}
        ends = [
            f["total_s"] if rule == "no_frontier" else f["cut_s"]
            for r in runs.values()
            for f in r.values()
        ]
        if not ends:
            continue
        grid = np.arange(0.0, max(ends) + GRID_S, GRID_S)
        for m, r in runs.items():
            if not r:
                continue
            stack = []
            for f in r.values():
                t, c = np.array(f["curve_t"]), np.array(f["curve_c"])
                if rule != "no_frontier":
                    keep = t <= f["cut_s"]
                    t, c = t[keep], c[keep]
                stack.append(np.interp(grid, t, c, left=0.0, right=c[-1]))
            a = np.vstack(stack)
            out.append(
                pl.DataFrame(
                    {
                        "env": env,
                        "method": m,
                        "t_s": grid,
                        "mean": a.mean(axis=0),
                        "std": a.std(axis=0, ddof=1),
                        "n": len(stack),
                    }
                )
            )
    return pl.concat(out)


def _fmt(x: float | None, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def write_csv(frame: pl.DataFrame, path: Path) -> None:
    atomic_write(path, frame.write_csv())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    out: Path = args.out
    prov, used = load(args.root)
    write_csv(
        prov.select(
            "cell",
            "env",
            "method",
            "seed",
            "status",
            "used",
            "log",
            "log_sha256",
            "git_commit",
            "source_sha256",
            "weights_sha256",
            "wall_time_s",
        ).sort("cell", "env", "method", "seed"),
        out / "provenance.csv",
    )
    summary = summary_rows(used)
    tests = tests_rows(used)
    verdict = verdicts(summary, tests)
    kendall = kendall_rows(summary)
    effect = lambda_effect(used)
    write_csv(summary, out / "summary.csv")
    write_csv(tests, out / "tests.csv")
    write_csv(verdict, out / "verdicts.csv")
    write_csv(kendall, out / "kendall.csv")
    write_csv(effect, out / "lambda_effect.csv")
    per_run = prov.filter(pl.col("used")).select(
        "cell",
        "env",
        "method",
        "seed",
        "status",
        "total_s",
        "t99_s",
        "coverage_end",
        "path_m",
        "cut_fired",
        "cut_step",
        "cut_s",
        "cut_coverage",
        "cut_t99_s",
    )
    write_csv(per_run.sort("cell", "env", "method", "seed"), out / "runs.csv")
    for cell, rule in product(CELLS, RULES):
        md, tex, data = table2(summary, cell, rule)
        stem = f"table2_{cell}_{rule}"  # names with dots: no with_suffix
        atomic_write(out / f"{stem}.md", md)
        atomic_write(out / f"{stem}.tex", tex)
        write_csv(data, out / f"{stem}.csv")
        fig = plot_coverage(curves(used, cell, rule))
        fig.suptitle(f"Fig. 5: {CELL_TEXT[cell]}, stop: {RULE_TEXT[rule]} (seeds 10-29)")
        save_figure(fig, out / f"fig5_{cell}_{rule}.png", overwrite=True)

    lines = [
        "# Confirmatory study: results",
        "",
        "Written by `analyse.py` from the runs of `run_confirm.sh` (plan: `plan.md`).",
        "",
        f"Runs found {len(prov)}, counted {int(prov['used'].sum())}; source sha256 "
        f"{', '.join(sorted(set(prov.filter(pl.col('used'))['source_sha256'])))}; git commit "
        f"{', '.join(sorted(set(prov.filter(pl.col('used'))['git_commit'])))}; run wall time "
        f"{_fmt(float(prov['wall_time_s'].sum()), 0)} s summed over runs.",
        "",
        "## Primary: does PI_m have the lowest mean total exploration time, Holm-significant "
        "against each of the six? (lambda 0.5 per m)",
        "",
    ]
    for rule in RULES:
        v = verdict.filter(
            (pl.col("cell") == "lambda0.5")
            & (pl.col("rule") == rule)
            & (pl.col("endpoint") == "total")
        )
        n_hold = int(v["holds"].sum())
        if n_hold == len(ENVS):
            head = "the headline holds (4 of 4 environments)"
        elif n_hold:
            head = f"the headline holds in {n_hold} of 4 environments"
        else:
            head = f"the headline does not hold under reading lambda 0.5 per m, {RULE_TEXT[rule]}"
        lines.append(f"- **Stop rule {RULE_TEXT[rule]}**: {head}.")
        for r in v.iter_rows(named=True):
            lines.append(
                f"  - {r['env']}: fastest {r['fastest']}; PI_m significantly faster than "
                f"{r['pim_significant_vs']} of {r['of']}; holds: {'yes' if r['holds'] else 'no'}"
            )
    lines += [
        "",
        "## Per comparison (d = t_other - t_PI_m, exact Wilcoxon, Holm over the comparisons "
        "of a row's cell, rule, endpoint and env: six, or two in the control)",
        "",
        "The control's comparisons are not named by the plan: exploratory.",
        "",
    ]
    lines += [
        "| role | cell | rule | endpoint | env | other | n | PI_m wins | mean d s | W+ | p | "
        "p Holm | sig |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in tests.iter_rows(named=True):
        lines.append(
            f"| {r['role']} | {r['cell']} | {r['rule']} | {r['endpoint']} | {r['env']} | "
            f"{r['other']} | {r['n']} | {r['pim_wins']} | {_fmt(r['mean_d_s'])} | "
            f"{r['W_plus']:.1f} | "
            f"{r['p']:.4g} | {r['p_holm']:.4g} | {'yes' if r['significant'] else 'no'} |"
        )
    lines += ["", "## Verdicts (lambda 0.5 per m; total time primary, time to 99% secondary)", ""]
    lines += ["| cell | rule | endpoint | env | fastest | PI_m sig. vs | holds |", "|---|" * 7]
    lines[-1] = "|---|---|---|---|---|---|---|"
    for r in verdict.iter_rows(named=True):
        lines.append(
            f"| {r['cell']} | {r['rule']} | {r['endpoint']} | {r['env']} | {r['fastest']} | "
            f"{r['pim_significant_vs']}/{r['of']} | {'yes' if r['holds'] else 'no'} |"
        )
    lines += ["", "## Secondary: Kendall tau-b against the paper's Table II ranking", ""]
    lines += ["| rule | env | tau-b |", "|---|---|---|"]
    for r in kendall.iter_rows(named=True):
        lines.append(f"| {r['rule']} | {r['env']} | {r['kendall_tau_b']:.3f} |")
    lines += [
        "",
        "## Secondary: the control's lambda effect (E > 0: lambda 0.5 helps PI_m)",
        "",
        "| rule | env | against | n | E s | 95% CI s | margin s | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in effect.iter_rows(named=True):
        lines.append(
            f"| {r['rule']} | {r['env']} | {r['against']} | {r['n']} | {r['E_s']:.1f} | "
            f"[{r['ci_lo_s']:.1f}, {r['ci_hi_s']:.1f}] | {r['margin_s']:.1f} | {r['verdict']} |"
        )
    lines += ["", "## Means per cell (mean (std) s, finished/n, flagged)", ""]
    lines += [
        "| cell | rule | endpoint | env | method | mean (std) | finished/n | flagged | cov end |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary.iter_rows(named=True):
        lines.append(
            f"| {r['cell']} | {r['rule']} | {r['endpoint']} | {r['env']} | {r['method']} | "
            f"{_fmt(r['mean_s'])} ({_fmt(r['std_s'])}) | {r['finished']}/{r['n']} | "
            f"{r['flagged']} | {_fmt(r['coverage_mean'], 4)} |"
        )
    lines += [
        "",
        "flagged: total time, runs not finished (capped/stalled, counted at their end); time to "
        "99%, runs that never reached 99% (no-frontier arm: counted at their end time; "
        "frontier-size arm: stopped below 99%, not tested).",
    ]
    atomic_write(out / "results.md", "\n".join(lines) + "\n")
    print("\n".join(lines[:40]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
