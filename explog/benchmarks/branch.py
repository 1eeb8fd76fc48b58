"""``explog bench --only branch``: what a branch costs against the suffix it replaces.

A branch of a log with state snapshots restores decision K's and simulates the suffix alone
(plus start-up: reading the parent, building the world, replaying the physics' motion
commands, copying the prefix's records); a branch of a log without them re-simulates the
prefix, so it costs prefix + suffix + the prefix check (explog/branch.py). The section writes
one parent run with snapshots (env1, I_m, seed 0, capped at 300 s simulated, MCAP inline, no
.rrd; after one untimed warm-up run that compiles the kernels), noting the wall clock at each
decision, then branches it with the same settings at a quarter, half and three quarters of its
decisions both ways, in this one process; each ratio is the branch's wall time over the wall
time the suffix (decision K to the end) took inside the parent run.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from explorer.paths import ENVIRONMENTS

BENCH_ENV = f"{ENVIRONMENTS}/env1.json"


@dataclass(frozen=True)
class BranchTiming:
    at_step: int
    steps: int
    run_s: float  # the whole parent run
    suffix_s: float  # decision K to the end, inside the parent run
    branch_s: float  # the branch by re-simulation: prefix + suffix + prefix check
    snapshot_s: float = float("nan")  # the branch from decision K's snapshot
    startup_s: float = float("nan")  # of which before decision K (checks, restore, prefix copy)

    @property
    def ratio(self) -> float:
        return self.branch_s / self.suffix_s

    @property
    def snapshot_ratio(self) -> float:
        """The snapshot branch's suffix over the suffix in the run (start-up apart)."""
        return (self.snapshot_s - self.startup_s) / self.suffix_s


def _parent(out: Path) -> tuple[Path, list[float], float]:
    """Write the parent; returns its log, the wall clock at each decision and the run's end."""
    from explog import service
    from explorer.records import RunStart, StepRecord
    from explorer.rollout import rollout
    from recorder import RunWriter

    config = service.build_config(BENCH_ENV, "I_m", 0, planner__time_cap_s=300.0)
    inputs = service.prepare_run(config)
    at: list[float] = []
    t0 = time.perf_counter()
    with RunWriter(out, rrd=False) as writer:
        for record in rollout(config, plan=inputs.plan, predictor=inputs.predictor, snapshots=True):
            if isinstance(record, RunStart):
                record = replace(record, provenance=dict(inputs.provenance))
            if isinstance(record, StepRecord):  # yielded once decided: its start was earlier
                at.append(time.perf_counter() - t0 - record.timings_s.step_s)
            writer.write(record)
    return writer.mcap_path, at, time.perf_counter() - t0


def branch_cost(repeats: int = 3) -> list[BranchTiming]:
    """Every figure is the minimum of ``repeats`` runs (the parent, each branch both ways): on
    a shared machine the minimum is the least disturbed."""
    from explog.branch import run_branch
    from recorder import read_log

    with tempfile.TemporaryDirectory(prefix="explog-bench-branch-") as tmp:
        _parent(Path(tmp) / "warm-up")  # compiled kernels and caches, once per process
        parents = [_parent(Path(tmp) / f"parent{r}") for r in range(repeats)]
        path = parents[0][0]
        log = read_log(path)
        n = len(parents[0][1])
        out = []
        for k in sorted({n // 4, n // 2, (3 * n) // 4}):
            suffix = min(total - at[k] for _, at, total in parents)
            snap, startup, replayed = [], [], []
            for r in range(repeats):
                t0 = time.perf_counter()
                restored = run_branch(
                    path, at_step=k, out_dir=Path(tmp) / f"s{k}-{r}", rrd=False, log=log
                )
                t1 = time.perf_counter()
                assert restored.restored_at == k
                run_branch(
                    path,
                    at_step=k,
                    out_dir=Path(tmp) / f"k{k}-{r}",
                    rrd=False,
                    log=log,
                    use_snapshot=False,
                )
                replayed.append(time.perf_counter() - t1)
                snap.append(t1 - t0)
                startup.append(restored.startup_s)
            total = min(t for _, _, t in parents)
            out.append(
                BranchTiming(
                    k,
                    n,
                    total,
                    suffix,
                    min(replayed),
                    snapshot_s=min(snap),
                    startup_s=min(startup),
                )
            )
    return out


def format_branch_cost(rows: list[BranchTiming]) -> str:
    lines = [
        "branch from the snapshot (cost = start-up + suffix) beside the branch by "
        "re-simulation (prefix + suffix + prefix check), same process, each the minimum of 3 "
        "runs",
        f"parent: env1, I_m, seed 0, capped at 300 s simulated, with snapshots, "
        f"{rows[0].steps} decisions, {rows[0].run_s:.1f} s wall",
        "| at step | suffix in the run (s) | from snapshot (s) | of which start-up (s) | "
        "(snapshot - start-up) / suffix | snapshot / suffix | re-simulated (s) | "
        "re-simulated / suffix |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.at_step} | {r.suffix_s:.2f} | {r.snapshot_s:.2f} | {r.startup_s:.2f} | "
            f"{r.snapshot_ratio:.2f}x | {r.snapshot_s / r.suffix_s:.2f}x | {r.branch_s:.2f} | "
            f"{r.ratio:.2f}x |"
        )
    worst = max(r.snapshot_ratio for r in rows)
    lines.append(
        "start-up: the checks (the source tree's and the parent's sha256), building the world, "
        "restoring the snapshot, copying the prefix's records; "
        f"target: a branch from a snapshot at most 1.2x its suffix (plus start-up): worst "
        f"{worst:.2f}x ({'ok' if worst <= 1.2 else 'over'}); the re-simulated ratio is about "
        "run / suffix"
    )
    return "\n".join(lines)
