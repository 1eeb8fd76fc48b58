"""The reference-log part of the reliability campaign (``python -m tests.reliability``, which
runs it with :mod:`tests.reliability.hardening`): damaged logs, kills, bad input.

Three parts, each with fixed seeded counts, printing outcome counts:

- **damaged copies** of a reference log (truncations, a flipped byte in every region, zeroed
  4 KiB blocks, appended garbage, junk files, crafted inconsistent logs) through ``info``,
  ``verify`` and ``replay`` in-process. Outcomes per command: exit 0 / 1 / 2, *traceback* (an
  exception other than the CLI's exit), *hang* (no answer in 120 s) and *wrong*: a read that
  was accepted but is not the truth (not an exact prefix of the reference's steps, called
  complete when it is not, or any crafted log accepted);
- **kills** of real ``explog run`` processes (env1, I_m) at random moments: the parent, the
  recorder child, both, the process group, and a paused child whose parent is then killed.
  Steps lost = steps the run had handed to its writer (from its progress bar) minus steps in
  the log; the rule allows one (the step in flight);
- **bad input**: each class of the issue's list, counted as clean when it ends with exit 2,
  one stderr line, no traceback, nothing under the final name and no folder left behind.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "datasets" / "reference_logs" / "env1_I_m_s0.mcap"
ENV1 = ROOT / "datasets" / "environments" / "env1.json"
COMMANDS = ("info", "verify", "replay")
HANG_S = 120


class _Hang(Exception):
    pass


@dataclass
class DamageCounts:
    copies: Counter[str] = field(default_factory=Counter)  # class -> copies
    outcomes: dict[str, Counter[str]] = field(default_factory=dict)  # class -> outcome -> n

    def add(self, cls: str, outcome: str) -> None:
        self.outcomes.setdefault(cls, Counter())[outcome] += 1


def _step_key(step) -> bytes:  # type: ignore[no-untyped-def]
    from recorder import codec

    parts = [codec.encode_step(step).SerializeToString(deterministic=True)]
    parts += [np.ascontiguousarray(step.log_odds).tobytes(), step.observed.tobytes()]
    if step.prediction is not None:
        parts += [step.prediction.mean.tobytes(), step.prediction.variance.tobytes()]
    return b"".join(parts)


def _judge_read(path: Path, truth_keys: list[bytes], truth_status: str, crafted: bool) -> str:
    """ "refused", "exact", "prefix" (truncated, said so) or "wrong"."""
    from explorer.errors import InputError
    from recorder import read_log

    try:
        log = read_log(path)
    except (InputError, FileNotFoundError):
        return "refused"
    if crafted:
        return "wrong"
    keys = [_step_key(s) for s in log.steps]
    if keys != truth_keys[: len(keys)]:
        return "wrong"
    if log.complete:
        return "exact" if len(keys) == len(truth_keys) and log.status == truth_status else "wrong"
    return "prefix" if log.truncated or log.summary is None else "wrong"


def _invoke(args: list[str]) -> str:
    """Run one CLI command in-process: "exit N", "traceback" or "hang"."""
    from typer.testing import CliRunner

    from explog.cli import app

    def alarm(signum: int, frame: FrameType | None) -> None:
        raise _Hang

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(HANG_S)
    try:
        result = CliRunner().invoke(app, args)
    except _Hang:
        return "hang"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    if isinstance(result.exception, _Hang):
        return "hang"
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        return "traceback"
    return f"exit {result.exit_code}"


def damaged_copies(
    reference: Path, work: Path, *, seed: int = 10, scale: int = 1
) -> Iterator[tuple[str, Path, bool]]:
    """(class, file, crafted) for every damaged copy, written under ``work``."""
    from tests.reliability import damage

    rng = np.random.default_rng(seed)
    data = reference.read_bytes()
    classes = [
        ("truncation", damage.truncations(data, rng, 30 * scale)),
        ("byte flip", damage.byte_flips(data, rng, 8 * scale)),
        ("zeroed 4 KiB block", damage.zeroed_blocks(data, rng, 30 * scale)),
        ("appended garbage", damage.appended_garbage(data, rng, 8 * scale)),
        ("junk file", damage.junk_files(rng, 12 * scale)),
    ]
    k = 0
    for cls, copies in classes:
        for _name, content in copies:
            path = work / f"copy{k}.mcap"
            path.write_bytes(content)
            k += 1
            yield cls, path, False
    for _name, path in damage.crafted(reference, work / "crafted"):
        yield "crafted", path, True


def run_damage(reference: Path = REFERENCE, *, scale: int = 1) -> DamageCounts:
    from recorder import read_log

    truth = read_log(reference)
    truth_keys = [_step_key(s) for s in truth.steps]
    counts = DamageCounts()
    with tempfile.TemporaryDirectory(prefix="explog-reliability-") as tmp:
        work = Path(tmp)
        for cls, path, crafted in damaged_copies(reference, work, scale=scale):
            counts.copies[cls] += 1
            verdict = _judge_read(path, truth_keys, str(truth.status), crafted)
            counts.add(cls, f"read {verdict}")
            for command in COMMANDS:
                args = [command, str(path)]
                if command == "replay":
                    args += ["--rrd", str(work / "out.rrd"), "--overwrite"]
                outcome = _invoke(args)
                if verdict == "wrong" and outcome in ("exit 0", "exit 1"):
                    outcome = "wrong"
                if command == "verify" and outcome == "exit 0" and verdict != "exact":
                    outcome = "wrong"  # verify said ok on less than the whole run
                counts.add(cls, f"{command} {outcome}")
    return counts


# -- kills ------------------------------------------------------------------------------------

PARENT = """
import pickle, sys, time
from explorer.records import StepRecord
from recorder import BackgroundRunWriter

records = pickle.load(open(sys.argv[1], "rb"))
w = BackgroundRunWriter(sys.argv[2], rrd=False, ack_timeout_s=float(sys.argv[3]))
for r in records:
    w.write(r)
    if isinstance(r, StepRecord):
        print("sent", r.step, flush=True)
        time.sleep(0.05)
w.close()
print("closed", flush=True)
"""


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@dataclass
class KillResult:
    target: str
    kind: str  # "writer" (recorded records, exact loss) or "run" (a real explog run)
    handed: int  # steps handed to the writer before the kill (-1: unknown)
    logged: int  # steps in the log afterwards (-1: no readable log)
    status: str
    prefix: bool  # the log's steps are exactly the first steps of the uninterrupted run


def _kill(proc: subprocess.Popen, target: str, child: int | None) -> None:  # type: ignore[type-arg]
    with contextlib.suppress(ProcessLookupError):  # it may have ended on its own already
        _kill_now(proc, target, child)


def _kill_now(proc: subprocess.Popen, target: str, child: int | None) -> None:  # type: ignore[type-arg]
    if target == "paused child" and child is not None:
        os.kill(child, signal.SIGSTOP)
        time.sleep(0.5)
    if target in ("parent", "paused child"):
        proc.kill()
    elif target == "group":
        os.killpg(proc.pid, signal.SIGKILL)
    elif target == "child" and child is not None:
        os.kill(child, signal.SIGKILL)
    elif target == "both":
        if child is not None:
            os.kill(child, signal.SIGKILL)
        proc.kill()
    if target == "paused child" and child is not None:
        time.sleep(0.2)
        os.kill(child, signal.SIGCONT)


def _outcome(out: Path, child: int | None, truth_keys: list[bytes]) -> tuple[int, str, bool]:
    from explorer.errors import InputError
    from recorder import read_log

    if child is not None:
        wait_end = time.time() + 60
        while _alive(child) and time.time() < wait_end:
            time.sleep(0.05)
    final, partial = out / "run.mcap", out / "run.mcap.partial"
    if not final.exists() and not partial.exists():
        return 0, "no log (killed before its start)", True
    try:
        log = read_log(final if final.exists() else partial)
    except (InputError, FileNotFoundError):
        return -1, "unreadable", False
    keys = [_step_key(s) for s in log.steps]
    return len(keys), str(log.status), keys == truth_keys[: len(keys)]


def kill_writer(
    target: str, delay_s: float, out: Path, records: Path, truth_keys: list[bytes]
) -> KillResult:
    """A writer fed the recorded records of a real run, ``target`` killed after ``delay_s``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-c", PARENT, str(records), str(out), "5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env=env,
        start_new_session=True,
        text=True,
    )
    end = time.time() + delay_s
    child = None
    while time.time() < end and proc.poll() is None:
        children = _children(proc.pid)
        child = children[0] if children else child
        time.sleep(0.01)
    children = _children(proc.pid)
    child = children[0] if children else child
    _kill(proc, target, child)
    stdout, _ = proc.communicate(timeout=300)
    sent = [int(line.split()[1]) for line in stdout.splitlines() if line.startswith("sent")]
    logged, status, prefix = _outcome(out, child, truth_keys)
    return KillResult(target, "writer", max(sent, default=-1) + 1, logged, status, prefix)


def kill_run(target: str, delay_s: float, out: Path, truth_keys: list[bytes]) -> KillResult:
    """A real ``explog run`` of env1 I_m seed 0 (the reference log's run), killed at random."""
    cmd = [sys.executable, "-m", "explog", "run", "--env", str(ENV1), "--method", "I_m"]
    cmd += ["--seed", "0", "--out", str(out), "--no-rrd", "--no-progress"]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True
    )
    end = time.time() + delay_s
    child = None
    while time.time() < end and proc.poll() is None:
        children = _children(proc.pid)
        child = children[0] if children else child
        time.sleep(0.02)
    _kill(proc, target, child)
    proc.wait(timeout=300)
    logged, status, prefix = _outcome(out, child, truth_keys)
    return KillResult(target, "run", -1, logged, status, prefix)


KILL_TARGETS = ("parent", "child", "both", "group", "paused child")


def run_kills(writer_kills: int = 8, run_kills: int = 2, *, seed: int = 10) -> list[KillResult]:
    """``writer_kills`` per target on a recorded run, ``run_kills`` per target on real runs."""
    import pickle

    from recorder import read_log

    rng = np.random.default_rng(seed)
    truth = read_log(REFERENCE)
    truth_keys = [_step_key(s) for s in truth.steps]
    results = []
    with tempfile.TemporaryDirectory(prefix="explog-kills-") as tmp:
        records = Path(tmp) / "records.pickle"
        with open(records, "wb") as f:
            pickle.dump(list(truth.records()), f)
        for k in range(writer_kills):
            for target in KILL_TARGETS:
                out = Path(tmp) / f"w_{target.replace(' ', '_')}{k}"
                delay = float(rng.uniform(0.0, 3.0))  # start-up (~1-2 s) and ~35 steps of 50 ms
                results.append(kill_writer(target, delay, out, records, truth_keys))
                shutil.rmtree(out, ignore_errors=True)
        for k in range(run_kills):
            for target in KILL_TARGETS:
                out = Path(tmp) / f"r_{target.replace(' ', '_')}{k}"
                delay = float(rng.uniform(0.5, 10.0))
                results.append(kill_run(target, delay, out, truth_keys))
                shutil.rmtree(out, ignore_errors=True)
    return results


# -- bad input ----------------------------------------------------------------------------------


def bad_inputs(work: Path) -> list[tuple[str, list[str], Path]]:
    """(class, explog arguments, the folder that must not be left behind)."""
    afile = work / "a_file"
    afile.write_text("x")
    locked = Path("/proc/explog-unwritable")  # nothing can be made there, not even by root
    huge = work / "huge.json"
    huge.write_text(
        '{"verts": [[0, 0], [1e300, 0], [1e300, 1e300], [0, 1e300]], "id": "huge", '
        '"room_category": {}, "room_num": 0, "bbox": {"min": [0, 0], "max": [1e300, 1e300]}}'
    )
    base = ["run", "--env", str(ENV1), "--no-rrd", "--no-progress"]
    return [
        ("--out an existing file", [*base, "--out", str(afile)], afile),
        ("--out FILE/sub", [*base, "--out", str(afile / "sub")], afile / "sub"),
        ("unwritable --out", [*base, "--out", str(locked / "run")], locked / "run"),
        (
            "300-character --name",
            [*base, "--out", str(work / "n"), "--name", "n" * 300],
            work / "n",
        ),
        (
            "--device cuda without CUDA",
            [*base, "--out", str(work / "c"), "--method", "PI_m", "--prediction.device", "cuda"],
            work / "c",
        ),
        (
            "--max-range-m 1e9",
            [*base, "--out", str(work / "r"), "--sensor.max-range-m", "1e9"],
            work / "r",
        ),
        (
            "plan with 1e300 coordinates",
            [*base[:1], "--env", str(huge), "--out", str(work / "h")],
            work / "h",
        ),
        ("--seed abc", [*base, "--out", str(work / "s"), "--seed", "abc"], work / "s"),
    ]


def run_bad_inputs() -> list[tuple[str, bool, str]]:
    """(class, clean, first stderr line) per bad input."""
    out = []
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with tempfile.TemporaryDirectory(prefix="explog-bad-") as tmp:
        work = Path(tmp)
        for cls, args, folder in bad_inputs(work):
            done = subprocess.run(
                [sys.executable, "-m", "explog", *args],
                capture_output=True,
                text=True,
                timeout=300,
                env=env,
            )
            lines = done.stderr.strip().splitlines()
            left = folder.is_dir() and not any(folder.iterdir()) or (folder / "run.mcap").exists()
            if cls == "--out an existing file":
                left = not folder.is_file()
            clean = done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr
            out.append((cls, clean and not left, lines[0] if lines else f"exit {done.returncode}"))
    return out


def format_campaign(
    damage: DamageCounts, kills: list[KillResult], bad: list[tuple[str, bool, str]]
) -> str:
    lines = [f"damaged copies of {REFERENCE.name} ({sum(damage.copies.values())} copies)"]
    for cls, n in damage.copies.items():
        outcome = damage.outcomes[cls]
        parts = ", ".join(f"{k} {v}" for k, v in sorted(outcome.items()))
        lines.append(f"  {cls:<20} {n:>4}  {parts}")
    bad_total: Counter[str] = Counter()
    for outcome in damage.outcomes.values():
        for k, v in outcome.items():
            for word in ("traceback", "hang", "wrong"):
                if word in k:
                    bad_total[word] += v
    lines.append(
        f"  totals: tracebacks {bad_total['traceback']}, hangs {bad_total['hang']}, "
        f"silently wrong reads {bad_total['wrong']}"
    )
    writer = [r for r in kills if r.kind == "writer"]
    lost = [r.handed - r.logged for r in writer if r.logged >= 0]
    unreadable = sum(r.logged < 0 for r in kills)
    not_prefix = sum(r.logged >= 0 and not r.prefix for r in kills)
    child_only = [r for r in kills if r.target == "child"]
    finished_by_parent = sum(r.status == "finished" for r in child_only)
    lines.append(
        f"kills: {len(kills)} ({len(writer)} of a writer fed a recorded env1 I_m run, "
        f"{len(kills) - len(writer)} of real explog runs; targets: {', '.join(KILL_TARGETS)})"
    )
    lines.append(
        f"  unreadable logs {unreadable}; logs not an exact prefix of the uninterrupted run "
        f"{not_prefix}; steps lost at most {max(lost, default=0)} (allowed 1: the step in "
        f"flight; measured on the writer kills); child-only kills finished by the parent "
        f"{finished_by_parent}/{len(child_only)}"
    )
    for target in KILL_TARGETS:
        mine = [r for r in kills if r.target == target]
        losses = [r.handed - r.logged for r in mine if r.kind == "writer" and r.logged >= 0]
        statuses = Counter(r.status for r in mine)
        lines.append(
            f"  {target:<13} {len(mine):>3} kills, lost per writer kill "
            f"{sorted(Counter(losses).items())}, statuses {dict(statuses)}"
        )
    clean = sum(ok for _c, ok, _l in bad)
    lines.append(f"bad inputs: {clean}/{len(bad)} clean (exit 2, one line, nothing left)")
    for cls, ok, line in bad:
        lines.append(f"  {'ok ' if ok else 'BAD'} {cls:<30} {line[:100]}")
    return "\n".join(lines)


def campaign_problems(
    damage: DamageCounts, kills: list[KillResult], bad: list[tuple[str, bool, str]]
) -> int:
    """What :func:`format_campaign` reports that must be 0: tracebacks, hangs and silently
    wrong reads of damaged copies, unreadable logs and logs not an exact prefix after a kill,
    more than one step lost by a writer kill, bad inputs not handled cleanly."""
    wrong = sum(
        v
        for outcome in damage.outcomes.values()
        for k, v in outcome.items()
        if any(word in k for word in ("traceback", "hang", "wrong"))
    )
    lost = [r.handed - r.logged for r in kills if r.kind == "writer" and r.logged >= 0]
    broken = sum(r.logged < 0 or not r.prefix for r in kills)
    return wrong + broken + sum(n > 1 for n in lost) + sum(not ok for _c, ok, _l in bad)
