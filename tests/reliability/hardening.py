"""The hardening part of the reliability campaign (issue 26), run by ``python -m
tests.reliability`` (``--quick``: its in-process part only).

Counts, which the issue's "done when" wants at 0 (and resume at exactly once):

- **damaged logs**: seeded damaged copies of a synthetic log (cuts, a flipped byte in every
  region, zeroed pages, appended garbage, junk files, crafted inconsistent logs) and
  *splices*: the run description or provenance attachment of another run's log (valid CRC)
  put into this one, kept complete or cut at many places. Each is read with ``read_log``
  (the full campaign: also through ``info``, ``verify`` and ``replay``). Counted: tracebacks (an
  exception other than the one-line InputError), hangs (no answer in 60 s) and *silently
  wrong* reads: accepted although its steps are not an exact prefix of the truth, its
  description or provenance is not the truth's, a crafted or spliced copy accepted, or a
  cut copy called complete;
- **bad inputs**: every case of ``tests/hardening_cases.py`` (the full campaign: each in its
  own ``explog`` process with a 120 s limit), counted when it does not exit 2 or prints more
  than one line;
- **sweep resume** (full campaign): a pool sweep (``--ray``: and a Ray sweep) stopped by SIGTERM
  to its driver and by SIGINT to its process group, then run again: the rerun must run
  every interrupted run exactly once, and a third run none.

``tests/test_campaign.py`` runs the damaged-log part (over 300 copies) and the bad inputs
in-process in ``make test``.
"""

from __future__ import annotations

import os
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

from tests.reliability.campaign import _Hang, _invoke, _step_key

ROOT = Path(__file__).resolve().parents[2]
HANG_S = 60  # a read longer than this is a hang (the CLI runner has its own)


@dataclass
class Counts:
    copies: Counter[str] = field(default_factory=Counter)  # class -> copies
    outcomes: Counter[str] = field(default_factory=Counter)  # outcome -> count

    def bad(self) -> dict[str, int]:
        return {k: self.outcomes[k] for k in ("traceback", "hang", "wrong")}


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise _Hang


def _write(out: Path, seed: int) -> Path:
    from recorder import RunWriter
    from tests.recorder_fixtures import make_run

    with RunWriter(out, name="run", rrd=False, overwrite=True) as writer:
        for record in make_run(seed, n_steps=5, scans_per_step=2, timing_seed=0):
            writer.write(record)
    return out / "run.mcap"


def _attachment(data: bytes, name: str) -> tuple[int, int]:
    from tests.reliability.damage import regions

    for r in regions(data):
        if r.name == "attachment" and name.encode() in data[r.start : r.end]:
            return r.start, r.end
    raise ValueError(name)


def splices(truth: bytes, other: bytes, rng: np.random.Generator, n: int) -> Iterator[bytes]:
    """``truth`` with an attachment of ``other`` spliced in: complete, then cut ``n`` times."""
    from recorder import topics

    for name in topics.ATTACHMENTS:
        a0, a1 = _attachment(truth, name)
        b0, b1 = _attachment(other, name)
        spliced = truth[:a0] + other[b0:b1] + truth[a1:]
        yield spliced
        first = a0 + (b1 - b0) + 1
        for cut in sorted(rng.integers(first, len(spliced), size=n)):
            yield spliced[: int(cut)]


def damaged_copies(
    truth: Path, other: Path, work: Path, *, scale: int = 1, seed: int = 26
) -> Iterator[tuple[str, Path, bool]]:
    """(class, file, must be refused) for every copy, written under ``work``."""
    from tests.reliability import damage

    rng = np.random.default_rng(seed)
    data, other_data = truth.read_bytes(), other.read_bytes()
    classes = [
        ("truncation", damage.truncations(data, rng, 100 * scale), False),
        ("byte flip", damage.byte_flips(data, rng, 10 * scale), False),
        ("zeroed 4 KiB block", damage.zeroed_blocks(data, rng, 30 * scale), False),
        ("appended garbage", damage.appended_garbage(data, rng, 10 * scale), False),
        ("junk file", damage.junk_files(rng, 12 * scale), False),
    ]
    k = 0
    for cls, copies, refuse in classes:
        for _name, content in copies:
            path = work / f"copy{k}.mcap"
            path.write_bytes(content)
            k += 1
            yield cls, path, refuse
    for content in splices(data, other_data, rng, 45 * scale):
        path = work / f"copy{k}.mcap"
        path.write_bytes(content)
        k += 1
        yield "splice", path, True
    for _name, path in damage.crafted(truth, work / "crafted"):
        yield "crafted", path, True


def judge(path: Path, truth, must_refuse: bool) -> str:  # type: ignore[no-untyped-def]
    """ "refused", "exact", "prefix", "wrong", "traceback" or "hang" for one copy."""
    from explorer.errors import InputError
    from recorder import read_log

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_S)
    try:
        log = read_log(path)
    except (InputError, FileNotFoundError):
        return "refused"
    except _Hang:
        return "hang"
    except Exception:  # noqa: BLE001 - what the campaign counts
        return "traceback"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    if must_refuse:
        return "wrong"
    same = (
        dict(log.start.config) == dict(truth.start.config)
        and log.start.plan_json == truth.start.plan_json
        and tuple(log.start.metrics) == tuple(truth.start.metrics)
        and dict(log.provenance) == dict(truth.provenance)
    )
    keys = [_step_key(s) for s in log.steps]
    truth_keys = [_step_key(s) for s in truth.steps]
    if not same or keys != truth_keys[: len(keys)]:
        return "wrong"
    if log.complete:
        whole = len(keys) == len(truth_keys) and log.status == truth.status
        return "exact" if whole else "wrong"
    return "prefix" if log.truncated else "wrong"


def damage_campaign(*, scale: int = 1, cli: bool = False) -> Counts:
    """Every damaged copy read (``cli``: and through info, verify, replay)."""
    from recorder import read_log

    counts = Counts()
    with tempfile.TemporaryDirectory(prefix="explog-campaign-") as tmp:
        work = Path(tmp)
        truth_path, other_path = _write(work / "truth", 3), _write(work / "other", 4)
        truth = read_log(truth_path)
        for cls, path, refuse in damaged_copies(truth_path, other_path, work, scale=scale):
            counts.copies[cls] += 1
            verdict = judge(path, truth, refuse)
            counts.outcomes[verdict] += 1
            if not cli:
                continue
            for command in ("info", "verify", "replay"):
                args = [command, str(path)]
                if command == "replay":
                    args += ["--rrd", str(work / "out.rrd"), "--overwrite"]
                outcome = _invoke(args)
                if outcome in ("traceback", "hang"):
                    counts.outcomes[outcome] += 1
                elif verdict in ("refused",) and outcome != "exit 2":
                    counts.outcomes["wrong"] += 1
    return counts


def bad_input_campaign(*, subprocesses: bool = False) -> dict[str, str]:
    """Case -> "ok" or what was wrong ("exit N", "N lines", "traceback", "hang")."""
    from tests.hardening_cases import CASES

    out: dict[str, str] = {}
    for name, build in CASES.items():
        with tempfile.TemporaryDirectory(prefix="explog-bad-") as tmp:
            args, folder = build(Path(tmp))
            if subprocesses:
                try:
                    done = subprocess.run(
                        [sys.executable, "-m", "explog", *args],
                        capture_output=True,
                        text=True,
                        timeout=120,
                        cwd=tmp,
                    )
                except subprocess.TimeoutExpired:
                    out[name] = "hang"
                    continue
                code, text = done.returncode, done.stdout + done.stderr
            else:
                from tests.test_hardening_inputs import invoke

                result, text = invoke(args)
                if isinstance(result, str):
                    out[name] = result
                    continue
                code = result
            lines = [ln for ln in text.strip().splitlines() if ln.strip()]
            if "Traceback" in text:
                out[name] = "traceback"
            elif code != 2:
                out[name] = f"exit {code}"
            elif len(lines) != 1:
                out[name] = f"{len(lines)} lines"
            elif folder is not None and folder.exists():
                out[name] = "left a folder"
            else:
                out[name] = "ok"
    return out


def _sweep(out: Path, executor: str) -> list[str]:
    plan = ROOT / "datasets" / "environments" / "env1.json"
    return [
        sys.executable,
        "-m",
        "explog",
        "sweep",
        str(plan),
        "--methods",
        "I_m",
        "--seeds",
        "0-3",
        "--grid",
        "planner.time_cap_s=1000",
        "--executor",
        executor,
        "--workers",
        "2",
        "--out",
        str(out),
    ]


def _under_way(out: Path) -> bool:
    from recorder import read_log

    for partial in out.rglob("run.mcap.partial"):
        try:
            if read_log(partial).steps:
                return True
        except Exception:  # noqa: BLE001 - not written yet
            pass
    return False


def _runs_done_now(stderr: str) -> int:
    for line in stderr.splitlines():
        if " runs done now, " in line:
            return int(line.split()[0])
    return -1


def resume_campaign(executor: str, signum: int, group: bool, delay_s: float) -> dict[str, int]:
    """Stop a sweep after ``delay_s``, rerun it twice: interrupted runs, runs redone by the
    rerun, runs redone by the third run, the stop's exit code and how long it took (s)."""
    from recorder import read_log

    with tempfile.TemporaryDirectory(prefix="explog-resume-") as tmp:
        out = Path(tmp) / "sweep"
        proc = subprocess.Popen(
            _sweep(out, executor),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp,
            start_new_session=True,
        )
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and not _under_way(out):
            time.sleep(0.2)
        time.sleep(delay_s)  # runs under way
        t0 = time.monotonic()
        (os.killpg if group else os.kill)(proc.pid, signum)
        try:
            _out, stderr = proc.communicate(timeout=180)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            return {"hang": 1}
        stop_s = time.monotonic() - t0
        interrupted = sum(read_log(p).status == "interrupted" for p in out.rglob("run.mcap"))
        missing = 4 - sum(1 for _ in out.rglob("DONE.json"))
        again = subprocess.run(_sweep(out, executor), capture_output=True, text=True, cwd=tmp)
        third = subprocess.run(_sweep(out, executor), capture_output=True, text=True, cwd=tmp)
        return {
            "exit": proc.returncode,
            "stop_s": round(stop_s),
            # lines besides the progress of runs that ended before the signal
            "lines": sum(not ln.startswith("[") for ln in stderr.strip().splitlines()),
            "interrupted": interrupted,
            "not done": missing,
            "rerun ran": _runs_done_now(again.stderr),
            "third run ran": _runs_done_now(third.stderr),
        }


def run_hardening(*, full: bool, ray: bool = False, scale: int = 1) -> tuple[list[str], int]:
    """The hardening campaign's report lines and its number of problems (``full``: through the
    CLI, bad inputs in subprocesses, sweep kills; ``ray``: a Ray sweep's too)."""
    lines = []
    damage = damage_campaign(scale=scale, cli=full)
    lines.append(f"damaged logs: {sum(damage.copies.values())} copies ({dict(damage.copies)})")
    lines.append(f"  outcomes: {dict(damage.outcomes)}")
    bad = damage.bad()
    lines.append(
        f"  tracebacks {bad['traceback']}, hangs {bad['hang']}, silently wrong {bad['wrong']}"
    )
    inputs = bad_input_campaign(subprocesses=full)
    failing = {k: v for k, v in inputs.items() if v != "ok"}
    lines.append(
        f"bad inputs: {len(inputs)}; without exit 2 or with more than one line: {len(failing)}"
        + "".join(f"\n  {k}: {v}" for k, v in failing.items())
    )
    problems = sum(bad.values()) + len(failing)
    if full:
        executors = ["local"] + (["ray"] if ray else [])
        for executor in executors:
            for signum, group in ((signal.SIGTERM, False), (signal.SIGINT, True)):
                r = resume_campaign(executor, signum, group, delay_s=1.0)
                who = "group" if group else "driver"
                lines.append(f"sweep {executor}, {signal.Signals(signum).name} to the {who}: {r}")
                expected = 128 + signum
                exact = r.get("rerun ran") == r.get("not done") and r.get("third run ran") == 0
                if r.get("exit") != expected or not exact:
                    problems += 1
    return lines, problems
