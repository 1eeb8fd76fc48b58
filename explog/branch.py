"""Branch a logged run at a decision: the state at its start, then other settings from there.

How the state is obtained: **the snapshot when the log has one, re-simulation otherwise.**

- A log written with state snapshots (``/explog/snapshot``, :mod:`explorer.snapshot`; the
  default of ``explog run`` and ``explog sweep`` since they exist) holds, with each decision's
  step record, the rest of the rollout's state at its start. The branch restores decision
  ``K``'s (the physics by replaying the logged motion commands, which costs milliseconds),
  copies the parent's records before ``K`` into the branched log and simulates only the
  suffix: about the suffix's cost (``explog bench --only branch``).
- A log without them (written before, with ``--no-snapshots``, or under the periodic
  replanning policy) is re-simulated from what it embeds (the resolved configuration, the
  floor plan's text, the weights' sha256), as ``explog reproduce`` does: the rollout runs with
  the parent's configuration up to decision ``K`` and with the branch's from there
  (:mod:`explorer.branching`); the prefix it wrote is then compared message by message with the
  parent's (the record channels): a prefix that differs means another code version or
  platform, and the branch is refused (``--allow-version-mismatch`` runs it anyway and labels
  it approximate). This costs prefix + suffix.

Both are exact where they are accepted: the state at decision ``K`` is the state the parent
had (map, pose and physics body, clock, every random stream, goal attempt counters, given-up
cells), restored or reached by the same computation; the test branches at every decision of
its parents both ways and compares every message. A restored snapshot is checked against the
logged pose (the replayed physics must land on it bit for bit); a mismatch falls back to
re-simulation. The branched log holds snapshots exactly when its parent did.

The branched log is a complete log of its own; its provenance (``explog info``) holds
``branch.*`` keys: the parent log's sha256 and path, the step, the mode, what changed, the
replicate and its seeding, and whether the result is exact.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from explorer.branching import Branch, BranchMode
from explorer.config import RunConfig, with_values
from explorer.errors import InputError

REFUSED_PREFIXES = ("mapping.", "robot.", "sensor.")
"""Fields that would change the world or the state already reached (besides env_path and
seed): a branch continues a state, it cannot change what produced it."""
REFUSED_FIELDS = ("env_path", "seed")

RESEEDING = "SeedSequence(seed, spawn_key=(K, r)).spawn(5), streams in explorer.env.STREAMS order"


@dataclass(frozen=True)
class BranchResult:
    """What one branch wrote."""

    mcap_path: Path
    rrd_path: Path | None
    status: str
    exact: bool  # accepted without a mismatch and its prefix checked (not interrupted)
    changed: str
    prefix_note: str  # "" when the prefix matched the parent's
    wall_time_s: float
    restored_at: int | None = None  # the decision whose snapshot was restored; None: replayed
    checked_elsewhere: bool = False
    """The parent log is of another source tree and the re-simulated prefix matched it."""
    startup_s: float = float("nan")
    """Wall time before the first decision of the branch's own simulation: checks, building
    the world, restoring the snapshot (or re-simulating the prefix), copying the prefix."""


def refused_field(name: str) -> str | None:
    """Why a field may not be changed in a branch, or None."""
    if name in REFUSED_FIELDS or name.startswith(REFUSED_PREFIXES):
        return (
            f"{name} cannot be changed in a branch: it changes the world or the state already "
            "reached (env_path, seed, mapping.*, robot.*, sensor.* are fixed by the parent)"
        )
    return None


def branch_config(
    parent: RunConfig,
    *,
    method: str | None = None,
    values: Mapping[str, Any] | None = None,
    score_all: bool = False,
) -> tuple[RunConfig, str]:
    """The configuration from decision K on, and a one-line description of what changed
    (``parent``: the configuration the parent decided K with)."""
    new, changed, _ = _branch_config(parent, method=method, values=values, score_all=score_all)
    return new, changed


def _branch_config(
    parent: RunConfig,
    *,
    method: str | None,
    values: Mapping[str, Any] | None,
    score_all: bool,
) -> tuple[RunConfig, str, tuple[tuple[str, Any], ...]]:
    values = dict(values or {})
    for name in values:
        why = refused_field(name)
        if why is not None:
            raise InputError(why)
    if method is not None:
        values["method"] = method
    values["score_all"] = score_all  # a branch does not inherit --score-all
    new = with_values(parent, values)
    old_d, new_d = _flat(parent.to_dict()), _flat(new.to_dict())
    changed = [f"{k}: {old_d.get(k)} -> {v}" for k, v in new_d.items() if old_d.get(k) != v]
    return new, "; ".join(changed) or "nothing", tuple(sorted(values.items()))


def _flat(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@dataclass(frozen=True)
class VersionDifferences:
    """How this code and platform differ from the ones that wrote the parent log."""

    code: str | None  # the source tree hash differs (or the log records none)
    platform: tuple[str, ...]  # package versions a re-simulation depends on, and the CPU

    def all(self) -> list[str]:
        return [*([self.code] if self.code else []), *self.platform]


def version_differences(log: Any, *, network: bool) -> VersionDifferences:
    """How this code and platform differ from the parent's: its source tree hash, and the
    versions of the packages a re-simulation depends on (and the CPU)."""
    from analysis.provenance import SIMULATION_PACKAGES, platform_differences
    from explog.provenance import source_sha256

    code: str | None = None
    recorded = str(dict(log.start.provenance).get("source_sha256", ""))
    here = source_sha256(None)
    if not recorded:
        code = "the log records no source sha256 (written before provenance was logged)"
    elif recorded != here:
        code = f"code: source sha256 {recorded[:12]} in the log, {here[:12]} here"
    packages = [*SIMULATION_PACKAGES, *(["torch"] if network else [])]
    return VersionDifferences(code, tuple(platform_differences(log, packages)))


CHECKED_ELSEWHERE = "prefix re-simulated and checked under another source version"
"""What an exact branch of a log of another source tree says (docs/method.md section 9.6)."""


def prefix_difference(parent: Path, branch: Path, at_step: int) -> str | None:
    """The first message before decision ``at_step`` where the two logs differ, or None.

    Compared: the lossless record channels (``/explog/step``, ``/explog/scan``,
    ``/explog/prediction``, ``/map``), which hold the whole state the records carry; the
    display channels are drawn from those and the RunStart (a takeover's RunStart names the
    new method, whose values colour the viewpoints), so they may differ. Decision K's messages
    begin with its ``/map`` message."""
    import itertools

    from recorder import topics
    from recorder.compare import log_messages

    kept = {topics.STEP, topics.SCAN, topics.PREDICTION, topics.MAP}
    skip = frozenset(set(topics.ALL_SCHEMAS) - kept)
    pairs = itertools.zip_longest(log_messages(parent, skip=skip), log_messages(branch, skip=skip))
    for e, a in pairs:
        if e is not None and e.topic == topics.MAP and e.step >= at_step:
            return None
        if e is None or a is None:
            side = "parent" if e is None else "branch"
            return f"the {side} log ends before decision {at_step}"
        if (e.topic, e.step, e.log_time_ns) != (a.topic, a.step, a.log_time_ns) or (
            e.data != a.data and _record(e.topic, e.data) != _record(a.topic, a.data)
        ):
            return f"step {e.step}, channel {e.topic}: the re-simulated prefix differs"
    return None


def _record(topic: str, data: bytes) -> bytes:
    """A step message without its run id: a branch with other settings is another run (its
    configuration, hence its run id, differs), but its prefix holds the parent's records."""
    from recorder import topics
    from recorder.schema import Step

    if topic != topics.STEP:
        return data
    msg = Step()
    msg.ParseFromString(data)
    msg.ClearField("run_id")
    return msg.SerializeToString(deterministic=True)


def check_step(log: Any, at_step: int) -> None:
    """A decision the log holds (bad input otherwise)."""
    n = len(log.steps)
    if at_step < 0 or at_step >= n:
        raise InputError(
            f"--at-step {at_step} is beyond the log's decisions: it holds steps 0 to {n - 1}"
            if n
            else "the log holds no decision step to branch from"
        )


def run_branch(
    parent_path: Path | str,
    *,
    at_step: int,
    out_dir: Path,
    method: str | None = None,
    values: Mapping[str, Any] | None = None,
    score_all: bool = False,
    mode: BranchMode = "takeover",
    replicate: int | None = None,
    allow_version_mismatch: bool = False,
    name: str = "run",
    rrd: bool = True,
    overwrite: bool = False,
    weights: Path | None = None,
    log: Any = None,
    use_snapshot: bool = True,
) -> BranchResult:
    """Branch the log at ``parent_path`` at decision ``at_step`` into ``out_dir/NAME.mcap``.

    Bad input (InputError, nothing under ``out_dir/NAME.*`` changed): an ``out_dir`` that is
    or contains the parent log (:func:`recorder.outputs.check_out`), an unreadable, damaged or
    truncated log, a step it does not hold, a refused or unknown field, other weights, and
    (unless ``allow_version_mismatch``) another code version or platform or a re-simulated
    prefix that differs from the log's. ``log``: the parent already read (a caller branching
    one log many times). ``use_snapshot=False`` re-simulates the prefix even where the log
    has a snapshot (the bench's and the tests' comparison).
    """
    import time

    from explog.service import load_predictor, resolve_weights
    from explog.signals import stop_on_signals
    from explorer.records import RunStatus
    from explorer.snapshot import SnapshotMismatch, chain
    from explorer.world.floorplan import parse_plan
    from recorder import read_log
    from recorder.outputs import check_out
    from recorder.writer import missing_folders, prepare_output, remove_empty, stale_outputs

    wall0 = time.perf_counter()
    parent_path = Path(parent_path)
    check_out(out_dir, inputs=[parent_path, weights])  # never over the parent (section 9.4)
    if log is None:
        log = read_log(parent_path)
    if log.truncated or log.summary is None:
        raise InputError(f"{parent_path}: truncated log (its writer was killed); cannot branch")
    check_step(log, at_step)
    if mode not in ("takeover", "swap"):
        raise InputError(f"--mode must be takeover or swap, got {mode!r}")
    if replicate is not None and replicate < 0:
        raise InputError(f"replicate must be >= 0, got {replicate}")
    try:
        # A branched parent's decisions follow its own branch (docs/method.md section 9.6).
        base = logged_branch(log)
    except (TypeError, ValueError, KeyError) as exc:
        raise InputError(f"{parent_path}: the logged branch does not load ({exc})") from None
    try:
        root = base.parent if base is not None else RunConfig.from_dict(dict(log.start.config))
    except (InputError, TypeError) as exc:
        raise InputError(f"{parent_path}: the logged configuration does not load ({exc})") from None
    inherited = base.config_at(at_step) if base is not None else root
    config, changed, changes = _branch_config(
        inherited, method=method, values=values, score_all=score_all
    )
    branch = Branch(
        at_step, root, config, mode=mode, replicate=replicate, base=base, changes=changes
    )
    plan = parse_plan(log.start.plan_json, source=f"{parent_path} (embedded plan)")
    needs = any(c.uses_prediction for c in branch.configs())
    differences = version_differences(log, network=needs)
    if differences.platform and not allow_version_mismatch:
        raise InputError(
            f"{parent_path}: written by another version ({'; '.join(differences.all())}); "
            "the prefix cannot be re-simulated exactly (--allow-version-mismatch: approximate)"
        )
    # Another source tree only: re-simulate the prefix and compare it with the log's.
    check_elsewhere = differences.code is not None and not differences.platform
    approximate = [] if check_elsewhere else differences.all()
    predictor = None
    weights_sha = ""
    if needs:
        from analysis.provenance import recorded_weights_sha256

        path = resolve_weights(config, weights).prediction.weights_path
        branch = with_weights(branch, path)
        predictor = load_predictor(
            next(c for c in branch.configs() if c.uses_prediction), weights=Path(path)
        )
        assert predictor is not None
        weights_sha = predictor.weights_sha256
        recorded = recorded_weights_sha256(log)
        parent_configs = base.configs() if base is not None else (root,)
        parent_used = any(c.uses_prediction for c in parent_configs)
        if parent_used and recorded not in (None, weights_sha):
            raise InputError(
                f"weights differ: {path} has sha256 "
                f"{weights_sha[:12]}, the parent run used {str(recorded)[:12]}; pass --weights"
            )
    parent = branch.parent
    prepare_output(out_dir, name, rrd, overwrite=overwrite)  # refuse early, create nothing new
    stamp = functools.partial(  # the branch's provenance, but for what the check says
        _provenance,
        log,
        parent_path,
        branch,
        changed=changed,
        weights_sha256=weights_sha,
        weights_pin=getattr(predictor, "weights_pin", ""),
    )
    provenance = stamp(
        approximate=approximate, checked=differences.code if check_elsewhere else None
    )
    has_snapshots = chain(log.steps, at_step) is not None
    # A snapshot of another source tree is not restored: the prefix is re-simulated, checked.
    resume_at = chain(log.steps, at_step) if use_snapshot and not check_elsewhere else None
    out_dir = Path(out_dir)
    created = missing_folders(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.branch-", dir=out_dir))
    done = False
    try:
        with stop_on_signals() as stop:
            args = (log, tmp, name, rrd, parent, plan, predictor, stop, branch, provenance)
            t_written = time.perf_counter() - wall0
            try:
                writer, status = _write_branch(*args, snapshots=has_snapshots, resume_at=resume_at)
            except SnapshotMismatch:
                resume_at = None  # another pymunk build: the replay path checks the prefix
                writer, status = _write_branch(
                    *args, snapshots=has_snapshots, resume_at=None, overwrite=True
                )
        note = ""
        if status != RunStatus.INTERRUPTED and (resume_at is None or resume_at < at_step):
            found = prefix_difference(parent_path, writer.mcap_path, at_step)
            if found is not None:
                if not allow_version_mismatch:
                    why = (
                        f"written by another source version ({differences.code})"
                        if check_elsewhere
                        else "another code version or platform wrote the log"
                    )
                    raise InputError(
                        f"{parent_path}: version mismatch: {found} ({why}; "
                        "--allow-version-mismatch: branch anyway, labelled approximate)"
                    )
                note = found
                if check_elsewhere:  # the log written above claims the check passed: relabel
                    check_elsewhere = False
                    approximate = [*differences.all(), found]
                    provenance = stamp(approximate=approximate, checked=None)
                    with stop_on_signals() as stop:
                        args = (
                            log,
                            tmp,
                            name,
                            rrd,
                            parent,
                            plan,
                            predictor,
                            stop,
                            branch,
                            provenance,
                        )
                        writer, status = _write_branch(
                            *args, snapshots=has_snapshots, resume_at=None, overwrite=True
                        )
        final_mcap = out_dir / f"{name}.mcap"
        final_rrd = out_dir / f"{name}.rrd" if rrd else None
        if final_rrd is not None and writer.rrd_path is not None:
            os.replace(writer.rrd_path, final_rrd)
        os.replace(writer.mcap_path, final_mcap)
        if overwrite:  # an older run's .rrd must not stay beside a branch written without one
            for stale in stale_outputs(out_dir, name, rrd):
                stale.unlink(missing_ok=True)
        done = True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            remove_empty(created)
    return BranchResult(
        startup_s=t_written + getattr(writer, "first_decision_s", float("nan")),
        restored_at=resume_at,
        mcap_path=final_mcap,
        rrd_path=final_rrd,
        status=status,
        exact=not approximate and not note and status != RunStatus.INTERRUPTED,
        checked_elsewhere=check_elsewhere and status != RunStatus.INTERRUPTED,
        changed=changed,
        prefix_note=note,
        wall_time_s=time.perf_counter() - wall0,
    )


def _write_branch(  # type: ignore[no-untyped-def]
    log: Any,
    tmp: Path,
    name: str,
    rrd: bool,
    parent: RunConfig,
    plan,
    predictor,
    stop,
    branch: Branch,
    provenance: Mapping[str, str],
    *,
    snapshots: bool,
    resume_at: int | None,
    overwrite: bool = False,
):
    """Write the branched run into ``tmp``: with ``resume_at`` the parent's records before
    that decision, copied, then the rollout from its snapshot; else the whole re-simulation."""
    import time

    from explorer.records import RunStart, RunSummary, StepRecord
    from explorer.rollout import rollout
    from recorder import RunWriter

    t0 = time.perf_counter()
    writer = RunWriter(tmp, name=name, rrd=rrd, overwrite=overwrite)
    status = ""
    writer.first_decision_s = float("nan")  # type: ignore[attr-defined]
    resume = (log.steps, resume_at) if resume_at is not None else None
    provenance = {
        **provenance,
        "branch.state": (
            f"snapshot of decision {resume_at}"
            + (
                f", decisions {resume_at} to {branch.at_step - 1} re-simulated"
                if resume_at < branch.at_step
                else ""
            )
            if resume_at is not None
            else "re-simulated prefix"
        ),
    }
    try:
        records = rollout(
            parent,
            plan=plan,
            predictor=predictor,
            should_stop=stop,
            branch=branch,
            snapshots=snapshots,
            resume=resume,
        )
        for record in records:
            if isinstance(record, RunStart):
                writer.write(replace(record, provenance=dict(provenance)))
                if resume_at is not None:
                    for old in log.records():
                        if isinstance(old, StepRecord) and old.step >= resume_at:
                            break
                        if not isinstance(old, RunStart):
                            writer.write(old)
                continue
            if isinstance(record, StepRecord) and record.step == branch.at_step:
                # Up to the start of decision K: the record's own decision time is suffix.
                first = time.perf_counter() - t0 - record.timings_s.step_s
                writer.first_decision_s = first  # type: ignore[attr-defined]
            writer.write(record)
            if isinstance(record, RunSummary):
                status = str(record.status)
    finally:
        stop.hard_stop = False
        writer.close()
    return writer, status


def _provenance(
    log: Any,
    parent_path: Path,
    branch: Branch,
    *,
    changed: str,
    weights_sha256: str,
    weights_pin: str,
    approximate: Sequence[str],
    checked: str | None,
) -> dict[str, str]:
    from explog.provenance import run_provenance
    from explorer.io import sha256_file

    out = dict(
        run_provenance(branch.start_config, weights_sha256=weights_sha256, weights_pin=weights_pin)
    )
    exact = "exact"
    if approximate:
        exact = "approximate: " + "; ".join(approximate)
    elif checked is not None:
        exact = f"exact: {CHECKED_ELSEWHERE} ({checked})"
    out.update(
        {
            "branch.parent_sha256": sha256_file(parent_path),
            "branch.parent_log": str(parent_path),
            "branch.parent_method": branch.inherited_at(branch.at_step).method,
            "branch.at_step": str(branch.at_step),
            "branch.mode": branch.mode,
            "branch.changed": changed,
            "branch.replicate": "" if branch.replicate is None else str(branch.replicate),
            "branch.reseeding": RESEEDING if branch.replicate is not None else "none",
            "branch.exact": exact,
            # What explog reproduce needs to re-run the branch without its parent's log.
            "branch.parent_config": _json(branch.parent.to_dict()),
            "branch.config": _json(branch.config.to_dict()),
            "branch.changes": _json([list(kv) for kv in branch.changes]),
        }
    )
    if branch.base is not None:  # the parent's own branch, and its parents'
        out["branch.base"] = _json(_branch_dict(branch.base))
    return out


def _branch_dict(branch: Branch) -> dict[str, Any]:
    return {
        "at_step": branch.at_step,
        "mode": branch.mode,
        "replicate": branch.replicate,
        "parent_config": branch.parent.to_dict(),
        "config": branch.config.to_dict(),
        "changes": [list(kv) for kv in branch.changes],
        "base": None if branch.base is None else _branch_dict(branch.base),
    }


def _branch_of(d: Mapping[str, Any]) -> Branch:
    return Branch(
        int(d["at_step"]),
        RunConfig.from_dict(d["parent_config"]),
        RunConfig.from_dict(d["config"]),
        mode=d["mode"],
        replicate=None if d["replicate"] is None else int(d["replicate"]),
        base=None if d.get("base") is None else _branch_of(d["base"]),
        changes=tuple((str(k), v) for k, v in d.get("changes", [])),
    )


def with_weights(branch: Branch, weights_path: str) -> Branch:
    """``branch`` with every configuration of its chain loading ``weights_path``."""

    def at(c: RunConfig) -> RunConfig:
        return replace(c, prediction=replace(c.prediction, weights_path=weights_path))

    base = branch.base
    return replace(
        branch,
        parent=at(branch.parent),
        config=at(branch.config),
        base=None if base is None else with_weights(base, weights_path),
    )


def _json(value: Any) -> str:
    import json

    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def logged_branch(log: Any) -> Branch | None:
    """The :class:`Branch` that wrote a branched log (None for any other log), from its
    provenance; its parent's log where the provenance predates the recorded configurations.
    Bad input (one line) when neither is at hand."""
    import json

    p = dict(log.start.provenance)
    if "branch.at_step" not in p:
        return None
    k = int(p["branch.at_step"])
    mode = p.get("branch.mode", "takeover")
    replicate = int(p["branch.replicate"]) if p.get("branch.replicate") else None
    start = RunConfig.from_dict(dict(log.start.config))
    if "branch.parent_config" in p and "branch.config" in p:
        return _branch_of(
            {
                "at_step": k,
                "mode": mode,
                "replicate": replicate,
                "parent_config": json.loads(p["branch.parent_config"]),
                "config": json.loads(p["branch.config"]),
                "changes": json.loads(p.get("branch.changes", "[]")),
                "base": json.loads(p["branch.base"]) if "branch.base" in p else None,
            }
        )
    parent_log = Path(str(p.get("branch.parent_log", "")))
    hint = (
        f"branched log (decision {k} of {parent_log}, {mode}): reproduce its parent with "
        f"`explog reproduce {parent_log}` and branch it again with `explog branch {parent_log} "
        f"--at-step {k} --mode {mode}` ({p.get('branch.changed', '')})"
    )
    from explorer.io import sha256_file

    if not parent_log.is_file() or sha256_file(parent_log) != p.get("branch.parent_sha256"):
        raise InputError(hint + "; its parent's log is not at that path")
    from recorder import read_log

    parent = RunConfig.from_dict(dict(read_log(parent_log).start.config))
    if mode == "takeover":
        return Branch(k, parent, start, mode="takeover", replicate=replicate)
    raise InputError(hint + "; the log does not record the swapped decision's configuration")


def branch_lines(provenance: Mapping[str, Any]) -> list[str]:
    """``explog info``'s lines for a branched log (none for any other)."""
    if "branch.at_step" not in provenance:
        return []
    p = provenance
    lines = [
        f"branch of         {p.get('branch.parent_log')} (sha256 "
        f"{str(p.get('branch.parent_sha256'))[:12]}, method {p.get('branch.parent_method')})",
        f"branched at       decision {p.get('branch.at_step')} ({p.get('branch.mode')})",
        f"changed           {p.get('branch.changed')}",
    ]
    if p.get("branch.replicate"):
        lines.append(f"replicate         {p.get('branch.replicate')}: {p.get('branch.reseeding')}")
    if p.get("branch.state"):
        lines.append(f"state from        {p.get('branch.state')}")
    lines.append(f"exact             {p.get('branch.exact')}")
    return lines
