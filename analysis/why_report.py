"""The second study's results (issue 28) as ``results.md`` and CSV files.

:func:`why_report` loads the study (:func:`analysis.why_load.load_study`), computes every
table of :mod:`analysis.why` and writes, each atomically: ``results.md`` (a legend, what was
run and what was not with the reason, the verdict table per axis value x env x M x criterion,
the headline check, then per cell its means and paired tests), and ``means.csv``,
``tests.csv``, ``did_verdicts.csv``, ``headline.csv``, ``availability.csv``, ``excluded.csv``,
``provenance.csv`` (every log: its commit and weights sha256) and ``wall_times.csv`` (per
cell, the runs' wall times summed from their summary records).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import polars as pl

from analysis import why, why_verdicts
from analysis.loading import warn
from analysis.tables import DAGGER, fmt, write_atomic
from analysis.why import BASELINE
from analysis.why_load import Study, load_study

LEGEND = f"""\
Times are simulated seconds. A means cell reads `mean (std) k/n`: the mean and sample standard
deviation (ddof = 1) over the n counted runs, k of which finished (ended with no frontier left;
for axis 6, reached 99% observable coverage); `{DAGGER}j`: j of the n runs are counted at their
end time (capped or stalled; for time to 95%, runs that never reached 95% coverage; for axis 6,
runs that never reached 99% observable coverage). **Bold**: the fastest (lowest mean).

Paired tests: d = t(other) - t(reference), so positive means the reference (PI_m; in axis 5 the
oracle rows) is faster. `[lo, hi]`: the 95% percentile bootstrap interval of the mean of d
(10,000 resamples of the seeds, generator seed 0). p: the two-sided Wilcoxon signed-rank test;
p Holm: Holm-corrected within the comparisons against I_n and I_m of that cell, environment and
criterion (axis 5's comparison with the network PI_m is a family of its own); `*`: significant
at alpha = 0.05. `pairs k of n`: the test used k non-zero differences of the n seeds run by both
methods (a seed missing in one of them drops that pair).

Verdicts: E = mean over seeds k of [(t(M, v, k) - t(PI_m, v, k)) - (t(M, base, k) - t(PI_m,
base, k))], positive when the axis value v helps PI_m relative to M, with its 95% bootstrap
interval (10,000 resamples, seed 0), over the seeds present in all four. The margin is 10% of
the baseline's mean total exploration time of I_n in that environment. **supports**: the
interval lies entirely above 0 and E exceeds the margin; **ruled out**: the whole interval lies
within [-margin, +margin]; **against**: the interval lies entirely below 0; **inconclusive**:
anything else. The rules are tried in that order (an interval below 0 but within the margin
reads "ruled out"). Axis 5 takes PI_m (oracle) in place of PI_m at v and the network PI_m at
the baseline; its cell has no runs of M, so E is mean(t(PI_m, base) - t(PI_m (oracle))) for
either M. Axis 6 truncates the baseline's own runs at the first time observable coverage
reaches 99% (between decision steps, from each scan's observed count; see
`analysis/why_load.py`).

"Headline": the paper's headline would come out there: the reference is the fastest of the
cell's methods (axis 5: its oracle rows and the baseline's I_n, I_m and PI_m) and
significantly faster (Holm) than both I_n and I_m.
"""


def _p(x: float) -> str:
    return "-" if math.isnan(x) else (f"{x:.3f}" if x >= 0.001 else f"{x:.1e}")


def _interval(mean: float, lo: float, hi: float) -> str:
    if math.isnan(mean):
        return "-"
    return f"{mean:+.1f} [{lo:+.1f}, {hi:+.1f}]"


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def _mean_cell(row: dict) -> str:
    text = f"{fmt(row['mean_s'])} ({fmt(row['std_s'])}) {row['finished']}/{row['n']}"
    return text + (f" {DAGGER}{row['at_end']}" if row["at_end"] else "")


def _title(cell: why.Cell) -> str:
    return f"`{cell.name}`: {cell.value}"


def _availability_md(study: Study, wall: pl.DataFrame) -> list[str]:
    lines = [
        "## What was run",
        "",
        "Counted runs per cell and environment, or why none counts; the cell's wall time is the "
        "sum of its runs' wall times (summary records), all logs found; commit: the git commit "
        "of its counted runs (provenance.csv has every log's).",
        "",
        "| axis | cell | " + " | ".join(study.envs) + " | wall time | commit |",
        "|---|---|" + "---|" * len(study.envs) + "---|---|",
    ]
    used = study.provenance.filter(pl.col("used"))
    av = study.availability
    for cell in study.cells:
        row = [str(cell.axis), _title(cell)]
        for env in study.envs:
            a = av.filter((pl.col("cell") == cell.name) & (pl.col("env") == env))
            if a.is_empty():
                row.append("-")
                continue
            r = a.row(0, named=True)
            row.append(r["detail"] if r["status"] == "run" else f"not run: {r['detail']}")
        w = wall.filter(pl.col("cell") == cell.name)
        if cell.derived:
            row.append("none (baseline logs)")
        elif w.is_empty() or not w["logs"][0]:
            row.append("-")
        else:
            r = w.row(0, named=True)
            row.append(
                _duration(r["wall_time_s"])
                + f" ({r['logs']} logs"
                + (f", {r['without_wall_time']} unrecorded" if r["without_wall_time"] else "")
                + ")"
            )
        source = BASELINE if cell.derived else cell.name
        commits = sorted(set(used.filter(pl.col("cell") == source)["git_commit"]))
        row.append(", ".join(c[:12] + ("-dirty" if c.endswith("-dirty") else "") for c in commits)
                   or "-")  # fmt: skip
        lines.append("| " + " | ".join(row) + " |")
    return [*lines, ""]


def _verdict_md(study: Study, did: pl.DataFrame) -> list[str]:
    lines = [
        "## Verdicts",
        "",
        "Per axis value, environment, M and criterion (legend above). Not listed: cells and "
        "environments not run (see above).",
        "",
        "| axis | cell | env | criterion | M | pairs | E [95% CI] | margin | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for cell in study.cells:
        for r in did.filter(pl.col("cell") == cell.name).iter_rows(named=True):
            lines.append(
                f"| {cell.axis} | {_title(cell)} | {r['env']} | {why.CRITERIA[r['criterion']]} | "
                f"{r['M']} | {r['pairs']} | "
                f"{_interval(r['effect_s'], r['ci_low_s'], r['ci_high_s'])} | "
                f"{fmt(r['margin_s'])} | **{r['verdict']}** |"
            )
    return [*lines, ""]


def _headline_md(study: Study, head: pl.DataFrame) -> list[str]:
    lines = [
        "## Would the paper's headline come out?",
        "",
        "| cell | env | criterion | reference | fastest | sig. faster than I_n | "
        "sig. faster than I_m | headline |",
        "|---|---|---|---|---|---|---|---|",
    ]
    yes = {True: "yes", False: "no"}
    for cell in study.cells:
        for r in head.filter(pl.col("cell") == cell.name).iter_rows(named=True):
            lines.append(
                f"| {_title(cell)} | {r['env']} | {why.CRITERIA[r['criterion']]} | "
                f"{r['reference']} | {r['fastest']} | {yes[r['faster_than_I_n']]} | "
                f"{yes[r['faster_than_I_m']]} | **{yes[r['headline']]}** |"
            )
    return [*lines, ""]


def _cell_md(study: Study, cell: why.Cell, means: pl.DataFrame, tests: pl.DataFrame) -> list[str]:
    lines = [f"#### {_title(cell)}", ""]
    if cell.name == why.ORACLE:
        columns = [(why.ORACLE, m) for m in cell.methods]
        columns += [(why.BASELINE, m) for m in why.METHODS]
        lines += ["Means of the oracle rows beside the baseline's runs of I_n, I_m, PI_m.", ""]
    else:
        columns = [(cell.name, m) for m in cell.methods]
    if cell.derived:
        lines += [f"{why_verdicts.STOP_NOTE.capitalize()}.", ""]
    head = [m if c == cell.name else f"{m} (baseline)" for c, m in columns]
    av = study.availability.filter(pl.col("cell") == cell.name)
    if not (av["status"] == "run").any():
        reasons = sorted(set(av["detail"])) or ["-"]
        return [*lines, "Not run: " + "; ".join(reasons) + ".", ""]
    lines += [
        "| env | criterion | " + " | ".join(head) + " | fastest |",
        "|---|---|" + "---|" * len(columns) + "---|",
    ]
    for env in study.envs:
        a = av.filter(pl.col("env") == env)
        if a.is_empty() or a["status"][0] != "run":
            why_not = a["detail"][0] if not a.is_empty() else "-"
            lines.append(f"| {env} | not run: {why_not} |" + " |" * len(columns) + " |")
            continue
        for criterion, text in why.CRITERIA.items():
            cells_here = []
            for c, m in columns:
                hit = means.filter(
                    (pl.col("cell") == c)
                    & (pl.col("env") == env)
                    & (pl.col("criterion") == criterion)
                    & (pl.col("method") == m)
                )
                cells_here.append(None if hit.is_empty() else hit.row(0, named=True))
            best = why_verdicts.fastest(
                {h: r["mean_s"] for h, r in zip(head, cells_here, strict=True) if r is not None}
            )
            row = [env, text]
            for h, r in zip(head, cells_here, strict=True):
                text_cell = "not run" if r is None else _mean_cell(r)
                row.append(f"**{text_cell}**" if h in best else text_cell)
            row.append(", ".join(best) or "-")
            lines.append("| " + " | ".join(row) + " |")
    cell_tests = tests.filter(pl.col("cell") == cell.name)
    if cell_tests.is_empty():
        return [*lines, "", "No paired tests: the reference was not run.", ""]
    lines += [
        "",
        "| env | criterion | reference | against | d mean [95% CI] | pairs | p | p Holm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in cell_tests.iter_rows(named=True):
        against = r["method"] + (" (baseline)" if r["method_cell"] != cell.name else "")
        star = "*" if r["significant"] else ""
        lines.append(
            f"| {r['env']} | {why.CRITERIA[r['criterion']]} | {r['reference']} | {against} | "
            f"{_interval(r['mean_diff_s'], r['ci_low_s'], r['ci_high_s'])} | "
            f"{r['test_pairs']} of {r['pairs']} | {_p(r['p_value'])} | "
            f"{_p(r['p_holm'])}{star} |"
        )
    return [*lines, ""]


def wall_times(study: Study) -> pl.DataFrame:
    """Per cell: logs found, counted, and their wall times summed (summary records)."""
    prov = study.provenance
    return (
        prov.group_by("cell")
        .agg(
            pl.len().alias("logs"),
            pl.col("used").sum().alias("counted"),
            pl.col("wall_time_s").fill_nan(None).sum().alias("wall_time_s"),
            pl.col("wall_time_s")
            .filter(pl.col("used"))
            .fill_nan(None)
            .sum()
            .alias("counted_wall_time_s"),
            pl.col("wall_time_s").fill_nan(None).is_null().sum().alias("without_wall_time"),
        )
        .sort("cell")
    )


def why_report(
    root: Path,
    out: Path,
    *,
    envs: Sequence[str] = why.ENVS,
    cache_dir: Path | None = None,
    progress: bool = False,
    on_warning: Callable[[str], None] = warn,
) -> list[Path]:
    """Write the study's results into ``out`` (module docstring); returns the files."""
    study = load_study(
        root, envs=envs, cache_dir=cache_dir, progress=progress, on_warning=on_warning
    )
    for line in study.warnings:
        on_warning(line)
    means = why.means(study.times)
    tests = why.tests(study.times, study.cells, study.envs)
    did = why_verdicts.did_table(study.times, study.cells, study.envs)
    head = why_verdicts.headline(means, tests, study.cells, study.envs)
    wall = wall_times(study)
    commits = sorted({c for c in study.provenance.filter(pl.col("used"))["git_commit"] if c})
    lines = [
        "# The second pre-registered study (issue 28): results",
        "",
        f"Runs under `{root}`, analysed by `explog study {root} --plan why --out {out}`. The plan, "
        "fixed before the runs, is `plan.md`; every cell and environment it lists appears below, "
        "or is marked not run with the reason. Code version of the counted runs: "
        + (", ".join(f"`{c}`" for c in commits) or "unrecorded")
        + " (every log's commit and weights sha256: `provenance.csv`).",
        "",
        "## Legend",
        "",
        LEGEND,
        *_availability_md(study, wall),
        *_verdict_md(study, did),
        *_headline_md(study, head),
        "## Per cell",
        "",
    ]
    for axis in sorted({c.axis for c in study.cells}):
        lines += [f"### {why.AXIS_TITLES[axis]}", ""]
        for cell in (c for c in study.cells if c.axis == axis):
            lines += _cell_md(study, cell, means, tests)
    if not study.excluded.is_empty():
        lines += [
            "## Runs left out",
            "",
            "| cell | log | reason |",
            "|---|---|---|",
            *(
                f"| {r['cell']} | `{r['log']}` | {r['reason']} |"
                for r in study.excluded.iter_rows(named=True)
            ),  # fmt: skip
            "",
        ]
    out.mkdir(parents=True, exist_ok=True)
    files = [write_atomic(out / "results.md", "\n".join(lines).rstrip() + "\n")]
    tables = {
        "means": means,
        "tests": tests,
        "did_verdicts": did,
        "headline": head,
        "availability": study.availability,
        "excluded": study.excluded,
        "provenance": study.provenance,
        "wall_times": wall,
    }
    for name, table in tables.items():
        files.append(write_atomic(out / f"{name}.csv", table.write_csv()))
    return files
