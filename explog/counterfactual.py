"""``explog counterfactual``: what single decisions cost in seconds, by branching (issue 23).

For each parent log, each chosen decision K and each metric M, one branch (explog/branch.py):

- ``swap``: M decides decision K only, then the run's own method; its cost is the branch's
  exploration time (and time to 95% coverage) minus the parent's: the value of that one
  decision, in seconds;
- ``takeover``: M decides from K on: how much of the gap between the two methods arises after
  the coverage at K.

Beside each cost, the noise floor: ``--replicates R`` branches with the parent's own settings
whose random streams are reseeded at K (docs/method.md section 9.6); the floor is the sample
std of their exploration-time differences (with R = 1, the one difference's magnitude).

Branches run through the sweep executors (explog/executors.py), each in
``REPORT/branches/PARENT_SHA12/MODE/M/kK`` (replicates ``.../floor/kK/rR``) with a ``DONE.json``
marker holding the parent's sha256, the job's key and the result: a rerun skips every job whose
marker matches (resumable, keyed like a sweep's runs). A ``swap`` branch where M's choice at K
equals the run's own (same viewpoint and yaw, known from a ``--score-all`` parent by the
planner's goal rule on the logged values and path costs) would be the parent's suffix: it is
skipped and counted.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from explorer.errors import InputError

DONE = "DONE.json"
THRESHOLDS = (0.90, 0.95, 0.99)


@dataclass(frozen=True)
class BranchJob:
    parent: str
    parent_sha256: str
    at_step: int
    method: str  # M, or the parent's own method for a noise-floor replicate
    mode: str  # swap, takeover, floor
    replicate: int | None
    out_dir: str

    @property
    def key(self) -> str:
        tail = f"r{self.replicate}" if self.replicate is not None else ""
        return f"{self.parent_sha256[:12]}/{self.mode}/{self.method}/k{self.at_step}{tail}"


def run_branch_job(job: BranchJob) -> dict[str, Any]:
    """Worker: one branch, then its marker. Never raises: a failure is the result's error."""
    from explog.branch import run_branch
    from explorer.io import atomic_write
    from recorder import read_log

    out = Path(job.out_dir)
    marker = _marker(out)
    if marker is not None and marker.get("key") == job.key:
        return {**marker, "skipped": "done"}
    try:
        result = run_branch(
            job.parent,
            at_step=job.at_step,
            out_dir=out,
            method=job.method,
            mode="swap" if job.mode == "swap" else "takeover",
            replicate=job.replicate,
            rrd=False,
            overwrite=True,
        )
        log = read_log(result.mcap_path)
        assert log.summary is not None
        done = {
            "key": job.key,
            "parent_sha256": job.parent_sha256,
            "status": str(log.summary.status),
            "exploration_time_s": log.summary.exploration_time_s,
            "time_to_95_s": log.summary.end_game.time_to_95_s,
            "exact": result.exact,
            "wall_time_s": result.wall_time_s,
            "log": str(result.mcap_path),
        }
        if done["status"] == "interrupted":  # not done: a rerun runs it again
            return {"key": job.key, "error": "interrupted by a signal"}
        atomic_write(out / DONE, json.dumps(done, indent=1))
        return done
    except Exception as exc:  # reported per job, like a sweep's failed run
        return {"key": job.key, "error": f"{type(exc).__name__}: {exc}"}


def _marker(out: Path) -> dict[str, Any] | None:
    try:
        marker = json.loads((out / DONE).read_text())
    except (OSError, ValueError):
        return None
    return marker if isinstance(marker, dict) else None


def check_steps(text: str) -> list[int | float] | None:
    """The terms of ``--steps`` (None for ``all``): each a decision index K >= 0 (an int) or
    a coverage C in [0, 1] of a ``cov>=C`` term (a float), none repeated; anything else (an
    empty list or term, a NaN, a coverage beyond 1) is one InputError line."""
    hint = "--steps takes all, or comma-separated K (a decision, >= 0) and cov>=C (0 <= C <= 1)"
    if text.strip() == "all":
        return None
    terms: list[int | float] = []
    for term in (t.strip() for t in text.split(",")):
        value: int | float
        if term.startswith("cov>="):
            try:
                value = float(term.removeprefix("cov>="))
            except ValueError:
                raise InputError(f"{hint}; got {term!r} in {text!r}") from None
            if not 0.0 <= value <= 1.0:  # also NaN: coverage is a fraction of the free cells
                raise InputError(f"{hint}; got {term!r}: coverage is a fraction in [0, 1]")
        elif term.isascii() and term.isdigit():  # digits only: no sign, no blank
            value = int(term)
        else:
            raise InputError(f"{hint}; got {term!r} in {text!r}")
        if any(type(t) is type(value) and t == value for t in terms):
            raise InputError(f"{hint}; {term!r} is given twice in {text!r}")
        terms.append(value)
    return terms


def parse_steps(text: str, n_decisions: int, coverages: Sequence[float] = ()) -> list[int]:
    """``all`` -> every decision with a goal; ``cov>=C`` -> the first decision at coverage C
    or more (none if the run never reaches it); ``K,K,...`` -> those; terms may be mixed,
    ``cov>=0.9,cov>=0.95,cov>=0.99`` giving the first decision at each coverage. The grammar
    is :func:`check_steps`'s."""
    terms = check_steps(text)
    if terms is None:
        return list(range(n_decisions))
    steps: set[int] = set()
    for term in terms:
        if isinstance(term, float):
            steps.update([k for k, cov in enumerate(coverages[:n_decisions]) if cov >= term][:1])
        else:
            steps.add(term)
    return sorted(steps)


def same_choice(log: Any, k: int, method: str) -> bool:
    """Whether metric ``method``'s choice at step ``k`` is the run's own (same viewpoint and
    yaw), where the log scored it (``--score-all``); False when it cannot tell."""
    from analysis.frames import _costs_m, metric_choice
    from explorer.config import RunConfig

    st = log.steps[k]
    vp = st.viewpoints
    if st.goal is None or method not in vp.values:
        return False
    config = RunConfig.from_dict(dict(log.start.config))
    cost = _costs_m(st, log.start.geometry, config)
    lam = config.planner.distance_weight_per_m
    choice = metric_choice(vp.frontier_index, vp.values[method], cost, lam)
    own = st.goal.viewpoint_index
    if choice != own:
        return False
    return bool(vp.yaw_index[method][own] == vp.yaw_index[log.start.method][own])


@dataclass(frozen=True)
class Row:
    log: str
    env: str
    seed: int
    own: str
    step: int
    coverage: float
    sim_time_s: float
    metric: str
    mode: str
    parent_time_s: float
    branch_time_s: float | None
    cost_s: float | None  # branch - parent exploration time
    cost_95_s: float | None  # branch - parent time to 95%
    floor_s: float | None
    status: str
    view: str
    first_above: str = ""  # thresholds (THRESHOLDS) at which K is the run's first decision


def counterfactual(
    sources: Sequence[Path],
    out: Path,
    *,
    steps: str = "all",
    methods: Sequence[str] = ("I_n", "PI_m"),
    mode: str = "swap",
    replicates: int = 0,
    executor: str = "local",
    workers: int = 2,
    address: str | None = None,
    on_note: Any = None,
) -> tuple[list[Row], int]:
    """Run the branches and write the report; returns the rows and the swaps skipped."""
    from explog.executors import execute
    from explorer import registry
    from explorer.io import sha256_file
    from recorder import read_log
    from recorder.logfiles import find_logs

    if mode not in ("swap", "takeover"):
        raise InputError(f"--mode must be swap or takeover, got {mode!r}")
    for m in methods:
        if m not in registry.names():
            raise InputError(f"unknown method {m!r}; choose from {', '.join(registry.names())}")
    from explorer.validation import check_count

    check_count("--replicates", replicates)
    check_count("--workers", workers, low=1)
    check_steps(steps)
    jobs: list[BranchJob] = []
    parents: dict[str, tuple[Any, str]] = {}
    plan: list[tuple[str, int, str]] = []  # (parent, K, M) rows to report
    skipped = 0
    for path in find_logs(list(sources)):
        log = read_log(path)
        if log.truncated or log.summary is None:
            raise InputError(f"{path}: truncated log; cannot branch")
        sha = sha256_file(path)
        parents[str(path)] = (log, sha)
        with_goal = sum(1 for st in log.steps if st.goal is not None)
        ks = parse_steps(steps, with_goal, [st.coverage for st in log.steps])
        for k in ks:
            if k >= with_goal:
                raise InputError(
                    f"{path}: step {k} is beyond its decisions with a goal (0 to {with_goal - 1})"
                )
        base = out / "branches" / sha[:12]
        for k in ks:
            for m in methods:
                if m == log.start.method:  # the parent's own suffix (its floor: --replicates)
                    continue
                if mode == "swap" and same_choice(log, k, m):
                    skipped += 1
                    plan.append((str(path), k, m))
                    continue
                jobs.append(
                    BranchJob(str(path), sha, k, m, mode, None, str(base / mode / m / f"k{k}"))
                )
                plan.append((str(path), k, m))
            for r in range(replicates):
                own = log.start.method
                folder = base / "floor" / f"k{k}" / f"r{r}"
                jobs.append(BranchJob(str(path), sha, k, own, "floor", r, str(folder)))
    results: dict[str, dict[str, Any]] = {}
    for job, result in execute(
        jobs, run_branch_job, executor=executor, workers=workers, address=address, on_note=on_note
    ):
        results[job.key] = result
        if "error" in result and on_note is not None:
            on_note(f"branch {job.key} failed: {result['error']}")
    rows = _rows(plan, parents, results, mode=mode, replicates=replicates)
    write_report(rows, out, skipped=skipped, mode=mode)
    return rows, skipped


def _rows(
    plan: list[tuple[str, int, str]],
    parents: dict[str, tuple[Any, str]],
    results: dict[str, dict[str, Any]],
    *,
    mode: str,
    replicates: int,
) -> list[Row]:
    import statistics

    rows = []
    for path, k, m in plan:
        log, sha = parents[path]
        s = log.summary
        key = BranchJob(path, sha, k, m, mode, None, "").key
        res = results.get(key)
        st = log.steps[k]
        floor_d = []
        for r in range(replicates):
            fr = results.get(BranchJob(path, sha, k, log.start.method, "floor", r, "").key, {})
            if "exploration_time_s" in fr:
                floor_d.append(float(fr["exploration_time_s"]) - s.exploration_time_s)
        floor = None
        if len(floor_d) > 1:
            floor = statistics.stdev(floor_d)
        elif floor_d:
            floor = abs(floor_d[0])
        if res is None:  # skipped: the parent's own choice, so the parent's suffix
            t, t95, status, cost, cost95 = (
                s.exploration_time_s,
                s.end_game.time_to_95_s,
                "same choice",
                0.0,
                0.0,
            )
        elif "error" in res:
            t, t95, status, cost, cost95 = None, None, "error: " + res["error"], None, None
        else:
            t = float(res["exploration_time_s"])
            t95 = res["time_to_95_s"]
            status = str(res["status"]) + ("" if res.get("exact") else " (approximate)")
            cost = t - s.exploration_time_s
            p95 = s.end_game.time_to_95_s
            cost95 = None if t95 is None or p95 is None else float(t95) - p95
        cfg = log.start.config
        rows.append(
            Row(
                log=path,
                env=str(log.start.plan_name),
                seed=int(cfg["seed"]),
                own=log.start.method,
                step=k,
                coverage=float(st.coverage),
                sim_time_s=float(st.sim_time_s),
                metric=m,
                mode=mode,
                parent_time_s=float(s.exploration_time_s),
                branch_time_s=t,
                cost_s=cost,
                cost_95_s=cost95,
                floor_s=floor,
                status=status,
                view=f"explog view {path}  # step {k}",
                first_above=",".join(
                    f"{thr:.0%}"
                    for thr in THRESHOLDS
                    if st.coverage >= thr and not any(p.coverage >= thr for p in log.steps[:k])
                ),
            )
        )
    return rows


def _f(v: float | None, fmt: str = ".1f") -> str:
    return "" if v is None else format(v, fmt)


def gap_shares(rows: Sequence[Row]) -> list[tuple[str, str, str, float, str]]:
    """(log, metric, threshold, share, basis): the share of the total that comes from
    decisions at or above each coverage threshold.

    swap: of the summed decision costs of one run. takeover: of the gap between the run and
    its partner, the run of the takeover metric with the same plan and seed among the parents
    (docs/method.md section 9.6): (own time - branch time) / (own time - partner's time), for
    the takeover from the first decision at or above the threshold; a threshold at which no
    takeover was run (no such step among ``--steps``), or a run without a partner, gets no
    row."""
    out = []
    by: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        if r.cost_s is not None:
            by.setdefault((r.log, r.metric), []).append(r)
    partner = {(r.env, r.seed, r.own): r.parent_time_s for r in rows}
    for (log, m), rs in sorted(by.items()):
        rs.sort(key=lambda r: r.step)
        for thr in THRESHOLDS:
            if rs[0].mode == "swap":
                total = sum(r.cost_s or 0.0 for r in rs)
                part = sum(r.cost_s or 0.0 for r in rs if r.coverage >= thr)
                share = part / total if total else float("nan")
                out.append((log, m, f"{thr:.0%}", share, "summed swap costs"))
                continue
            other = partner.get((rs[0].env, rs[0].seed, m))
            label = f"{thr:.0%}"
            first = next((r for r in rs if label in r.first_above.split(",")), None)
            if other is None or first is None or first.cost_s is None:
                continue
            gap = first.parent_time_s - other
            share = -first.cost_s / gap if gap else float("nan")
            basis = f"gap {gap:+.1f} s to {m}'s run, takeover at step {first.step}"
            out.append((log, m, label, share, basis))
    return out


def pooled_gap_shares(
    rows: Sequence[Row],
) -> list[tuple[str, str, str, str, int, float, float, float, float]]:
    """(env, own, metric, threshold, n, own mean, partner mean, branch mean, share) over the
    seeds whose run has a takeover at the threshold and a partner (gap_shares): the share of
    the mean gap that the takeovers recover, (own mean - branch mean) / (own mean - partner
    mean)."""
    import statistics

    partner = {(r.env, r.seed, r.own): r.parent_time_s for r in rows}
    cells: dict[tuple[str, str, str, str], list[tuple[float, float, float]]] = {}
    for r in rows:
        if r.mode != "takeover" or r.branch_time_s is None:
            continue
        other = partner.get((r.env, r.seed, r.metric))
        if other is None:
            continue
        for label in filter(None, r.first_above.split(",")):
            key = (r.env, r.own, r.metric, label)
            cells.setdefault(key, []).append((r.parent_time_s, other, r.branch_time_s))
    out = []
    for (env, own, m, label), v in sorted(cells.items()):
        a, b, c = (statistics.fmean(x[i] for x in v) for i in range(3))
        share = (a - c) / (a - b) if a != b else float("nan")
        out.append((env, own, m, label, len(v), a, b, c, share))
    return out


def _tables(rows: Sequence[Row], mode: str) -> tuple[Any, Any]:
    """The report's two tables (analysis.tables.TextTable: Markdown and LaTeX)."""
    from analysis.tables import TextTable

    main = TextTable(
        header=(
            "env",
            "seed",
            "own",
            "step",
            "coverage",
            "metric",
            "cost (s)",
            "cost to 95% (s)",
            "floor (s)",
            "status",
        ),
        rows=[
            (
                r.env,
                str(r.seed),
                r.own,
                str(r.step),
                f"{r.coverage:.3f}",
                r.metric,
                _f(r.cost_s),
                _f(r.cost_95_s),
                _f(r.floor_s),
                r.status,
            )
            for r in rows
        ],
        caption=(
            f"Counterfactual decisions ({mode}): cost = branch minus parent exploration time "
            "(and time to 95% coverage), simulated s; floor = sample std of the reseeded "
            "replicates' differences, the noise a cost must exceed."
        ),
    )
    shares = TextTable(
        header=("log", "metric", "at or above", "share", "of"),
        rows=[
            (log, m, thr, f"{share:.2f}", basis) for log, m, thr, share, basis in gap_shares(rows)
        ],
        caption="Share of the total from decisions at or above a coverage.",
    )
    return main, shares


def decisions_that_mattered(
    rows: Sequence[Row], log: str, n: int = 3
) -> tuple[list[Row], list[Row]]:
    """Of one parent log's branches: the ``n`` largest positive costs (the metric's choice
    would have lengthened the run) and the ``n`` largest savings (negative costs), each
    largest first."""
    costed = [r for r in rows if r.log == log and r.cost_s is not None]
    costliest = sorted(
        (r for r in costed if (r.cost_s or 0.0) > 0), key=lambda r: -(r.cost_s or 0.0)
    )
    savings = sorted((r for r in costed if (r.cost_s or 0.0) < 0), key=lambda r: r.cost_s or 0.0)
    return costliest[:n], savings[:n]


def write_report(rows: Sequence[Row], out: Path, *, skipped: int, mode: str) -> None:
    """``counterfactual.md``, ``.csv`` and ``.tex`` (and ``counterfactual_shares.tex``), the
    regret figure as ``regret.png``, ``.svg`` and ``.pdf``; every file written atomically."""
    import io

    from analysis.tables import write_atomic

    out.mkdir(parents=True, exist_ok=True)
    fields = list(asdict(rows[0]).keys()) if rows else list(Row.__dataclass_fields__)
    buffer = io.StringIO()
    w = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(asdict(r))
    write_atomic(out / "counterfactual.csv", buffer.getvalue())
    main, shares = _tables(rows, mode)
    lines = [
        f"# Counterfactual decisions ({mode})",
        "",
        f"{len(rows)} (decision, metric) rows; {skipped} swap branch(es) skipped because the "
        "metric's choice was the run's own (the branch would be the parent's suffix).",
        "Cost = branch minus parent, in simulated seconds; floor = std of the reseeded "
        "replicates' differences (the noise a cost must exceed).",
        "",
        main.markdown(),
    ]
    lines += ["", "## Share of the total from decisions above a coverage", ""]
    lines.append(shares.markdown())
    pooled = pooled_gap_shares(rows)
    if pooled:
        lines += [
            "",
            "## Share of the gap between two methods, over seeds",
            "",
            "Each run's partner is the run of the takeover metric with the same plan and seed; "
            "share = (own mean - takeover mean) / (own mean - partner mean): the part of the "
            "mean gap that arises after the coverage (1: all of it, 0: none).",
            "",
            "| env | own | takeover by | from the first decision at | seeds | own mean (s) | "
            "partner mean (s) | takeover mean (s) | share of the gap |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for env, own, m, label, n, a, b, c, share in pooled:
            lines.append(
                f"| {env} | {own} | {m} | {label} | {n} | {a:.1f} | {b:.1f} | {c:.1f} | "
                f"{share:+.2f} |"
            )
    lines += [
        "",
        "## The decisions that mattered most, per run",
        "",
        "Costliest: the metric's choice would have cost that much (the run's own decision was "
        "worth it); largest savings: the metric's choice would have saved that much (the run's "
        "own decision lost it). Each beside its floor.",
        "",
    ]
    for log in sorted({r.log for r in rows}):
        costliest, savings = decisions_that_mattered(rows, log)
        for label, rs in (("costliest", costliest), ("largest saving", savings)):
            for r in rs:
                lines.append(
                    f"- {label}: {r.metric} at step {r.step} ({r.coverage:.1%}): "
                    f"{r.cost_s:+.1f} s (floor {_f(r.floor_s)} s); `{r.view}`"
                )
    write_atomic(out / "counterfactual.md", "\n".join(lines) + "\n")
    write_atomic(out / "counterfactual.tex", main.latex())
    write_atomic(out / "counterfactual_shares.tex", shares.latex())
    _figure(rows, out / "regret")


def _figure(rows: Sequence[Row], stem: Path) -> None:
    """Decision regret against the coverage at the decision, per metric, in the report
    figures' formats (analysis.figures: PNG, SVG, PDF, no dates inside)."""
    from analysis.figures import COLUMN_WIDTH_IN, FORMATS, pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 2.6))
    for m in sorted({r.metric for r in rows}):
        rs = [r for r in rows if r.metric == m and r.cost_s is not None]
        if not rs:
            continue
        ax.errorbar(
            [r.coverage for r in rs],
            [r.cost_s or 0.0 for r in rs],
            yerr=[r.floor_s or 0.0 for r in rs],
            fmt="o",
            label=m,
            capsize=2,
            markersize=3,
        )
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_xlabel("coverage at the decision")
    ax.set_ylabel("decision regret (s): branch - parent")
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    save_figure(fig, stem.with_suffix(FORMATS[0]), overwrite=True)
    fig.set_layout_engine("none")  # laid out once: the other formats reuse the positions
    for suffix in FORMATS[1:]:
        save_figure(fig, stem.with_suffix(suffix), overwrite=True)
    plt.close(fig)
