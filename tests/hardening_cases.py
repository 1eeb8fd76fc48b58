"""The bad inputs of issue 26, one builder each: (id, explog arguments, folder that must not
be left behind). Shared by tests/test_hardening_inputs.py (in-process) and the campaign
(``python -m tests.reliability``: subprocesses with a hang timeout)."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import zlib
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV1 = ROOT / "datasets" / "environments" / "env1.json"
TWO_ROOMS = ROOT / "tests" / "data" / "two_rooms.json"
REFERENCE = ROOT / "datasets" / "reference_logs" / "env1_I_m_s0.mcap"

Case = tuple[list[str], Path | None]  # (explog arguments, a folder that must not exist after)
Builder = Callable[[Path], Case]


def _run(work: Path, *flags: str, env: Path = ENV1) -> Case:
    out = work / "out"
    return (
        ["run", "--env", str(env), "--method", "I_m", "--seed", "3", *flags, "--out", str(out)]
        + ["--no-rrd", "--no-progress"],
        out,
    )


def _sweep(work: Path, *flags: str) -> Case:
    out = work / "sweep"
    return (["sweep", str(TWO_ROOMS), "--methods", "I_n", *flags, "--out", str(out)], out)


def _plan_file(work: Path, text: str, name: str = "plan.json") -> Path:
    path = work / name
    path.write_text(text)
    return path


def _nested_plan(work: Path) -> Case:
    return _run(work, env=_plan_file(work, "[" * 200_000 + "]" * 200_000))


def _many_vertices(work: Path) -> Case:
    n = 200_001
    verts = ",".join(f"[{k},{k % 2}]" for k in range(n))
    text = (
        f'{{"verts": [{verts}], "id": "big", "room_category": {{}}, "room_num": 0, '
        f'"bbox": {{"min": [0, 0], "max": [{n}, 1]}}}}'
    )
    return _run(work, env=_plan_file(work, text))


def _pgm(work: Path, w: int, h: int, name: str = "big.pgm") -> Path:
    path = work / name
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + bytes(1024))  # header; pixels cut short
    return path


def _map_yaml(work: Path, body: str, name: str = "map.yaml") -> Path:
    path = work / name
    path.write_text(body)
    return path


def _huge_pgm_map(work: Path, side: int) -> Case:
    _pgm(work, side, side)
    yaml = _map_yaml(work, "image: big.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    return _run(work, env=yaml)


def _nested_yaml(work: Path) -> Case:
    depth = 20_000
    yaml = _map_yaml(work, "a: " + "{b: " * depth + "1" + "}" * depth + "\n")
    return _run(work, env=yaml)


def _laughs(field: str) -> Builder:
    def build(work: Path) -> Case:
        lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
        for k in range(1, 9):
            prev = chr(ord("a") + k - 1)
            here = chr(ord("a") + k)
            lines.append(f"{here}: &{here} [" + ",".join(f"*{prev}" for _ in range(9)) + "]")
        lines += [f"{field}: *i", "resolution: 0.05", "origin: [0, 0, 0]"]
        if field != "image":
            lines.append("image: none.pgm")
        return _run(work, env=_map_yaml(work, "\n".join(lines) + "\n"))

    return build


def _zlib_bomb(work: Path) -> Case:
    payload = zlib.compress(bytes(256 << 20), 9)
    occ = bytes(13)  # what a 10 x 10 grid needs
    doc = {
        "format": "explog.occupancy_grid",
        "id": "bomb",
        "shape": [10, 10],
        "resolution_m": 0.1,
        "origin_m": [0.0, 0.0],
        "occupied_packbits_zlib_b64": base64.b64encode(payload).decode(),
        "sha256": hashlib.sha256(occ).hexdigest(),
    }
    return _run(work, env=_plan_file(work, json.dumps(doc)))


def _fifo_config(work: Path) -> Case:
    fifo = work / "run.toml"
    os.mkfifo(fifo)
    return _run(work, "--config", str(fifo))


def _long_name(command: str) -> Builder:
    def build(work: Path) -> Case:
        return ([command, str(work / ("a" * 300 + ".mcap"))], None)

    return build


def _a_file(work: Path) -> Path:
    path = work / "a_file"
    path.write_text("x")
    return path


def _import(work: Path, *flags: str, source: Path | None = None) -> Case:
    out = work / "imported" / "map.yaml"
    src = source if source is not None else ROOT / "tests" / "data" / "grids" / "ring.pgm"
    return (["envs", "import", str(src), "--resolution-m", "0.05", *flags, "--out", str(out)], out)


def _control_chars_name(work: Path) -> Case:
    path = work / "bad\x1ename.mcap"
    path.write_bytes(b"not a log")
    return (["info", str(path)], None)


def _branch(work: Path, *flags: str) -> Case:
    out = work / "branch"
    return (["branch", str(REFERENCE), "--at-step", "1", *flags, "--out", str(out)], out)


def _counterfactual(work: Path, *flags: str) -> Case:
    out = work / "cf"
    args = ["counterfactual", str(REFERENCE), "--methods", "I_n", "--executor", "inline"]
    return ([*args, *flags, "--out", str(out)], out)


def _calibration(work: Path, *flags: str) -> Case:
    out = work / "calibration"
    return (["calibration", str(REFERENCE), *flags, "--out", str(out)], out)


def _study_without_logs(work: Path) -> Case:
    (work / "study" / "headline").mkdir(parents=True)
    (work / "study" / "README.md").write_text("a study folder without logs\n")
    out = work / "results"
    return (["study", str(work / "study"), "--out", str(out)], out)


def _nested_block_yaml(work: Path) -> Case:
    return _run(work, env=_map_yaml(work, "- " * 20_000 + "1\n"))


CASES: dict[str, Builder] = {
    # 4: NaN and inf settings
    "range-noise nan": lambda w: _run(w, "--sensor.range-noise-std-m", "nan"),
    "range-noise inf": lambda w: _run(w, "--sensor.range-noise-std-m", "inf"),
    "distance-weight nan": lambda w: _run(w, "--planner.distance-weight-per-m", "nan"),
    "distance-weight inf": lambda w: _run(w, "--planner.distance-weight-per-m", "inf"),
    "viewpoint-min-radius nan": lambda w: _run(w, "--planner.viewpoint-min-radius-m", "nan"),
    "blocked-margin nan": lambda w: _run(w, "--planner.blocked-margin-cells", "nan"),
    "--grid value nan": lambda w: _sweep(w, "--grid", "sensor.range_noise_std_m=0,nan"),
    # 5: tracebacks on hostile files and values
    "plan of 200000 nested brackets": _nested_plan,
    "deeply nested map YAML": _nested_yaml,
    "map YAML with a 50000 x 50000 PGM": lambda w: _huge_pgm_map(w, 50_000),
    "envs import of a 50000 x 50000 PGM": lambda w: _import(w, source=_pgm(w, 50_000, 50_000)),
    "envs import --drop-slivers-m 1e9": lambda w: _import(w, "--drop-slivers-m", "1e9"),
    "sweep --seeds 0-999999999": lambda w: _sweep(w, "--seeds", "0-999999999"),
    "info on a 300-character name": _long_name("info"),
    "verify on a 300-character name": _long_name("verify"),
    # 6: hangs
    "--planner.n-yaws 100000000": lambda w: _run(w, "--planner.n-yaws", "100000000"),
    "--sensor.scan-period-s 1e-300": lambda w: _run(w, "--sensor.scan-period-s", "1e-300"),
    "plan of 200001 vertices": _many_vertices,
    "billion laughs in mode": _laughs("mode"),
    "billion laughs in image": _laughs("image"),
    "--config FIFO": _fifo_config,
    # 7: memory before refusal
    "grid plan zlib bomb": _zlib_bomb,
    "--planner.viewpoints-per-frontier 1e9": lambda w: _run(
        w, "--planner.viewpoints-per-frontier", "1000000000"
    ),
    "--sensor.n-beams 1e10": lambda w: _run(w, "--sensor.n-beams", "10000000000"),
    "--planner.fsmi-half-window 1e12": lambda w: _run(
        w, "--planner.fsmi-half-window", "1000000000000"
    ),
    # 8: exit 2 in exactly one line
    "map YAML with a 10000 x 10000 PGM": lambda w: _huge_pgm_map(w, 10_000),
    "table on a non-log file": lambda w: (["table", str(_a_file(w))], None),
    "analyze --out FILE": lambda w: (
        ["analyze", str(ROOT / "datasets" / "sweep_fixture"), "--out", str(_a_file(w))],
        None,
    ),
    "sweep --out FILE": lambda w: (["sweep", str(TWO_ROOMS), "--out", str(_a_file(w))], None),
    # 9: raw bytes escaped
    "control character in a file name": _control_chars_name,
    # issue 33, item 6: every value bounded before work starts, strict grammars
    "--sensor.scan-period-s 1e300": lambda w: _run(w, "--sensor.scan-period-s", "1e300"),
    "--sensor.fov-rad 1e-300": lambda w: _run(w, "--sensor.fov-rad", "1e-300"),
    "--robot.angular-speed-radps 1e-300": lambda w: _run(
        w, "--robot.angular-speed-radps", "1e-300"
    ),
    "--planner.replan-period-s 1e300": lambda w: _run(
        w, "--planner.replanning", "periodic", "--planner.replan-period-s", "1e300"
    ),
    "branch --replicates 1000000000": lambda w: _branch(w, "--replicates", "1000000000"),
    "branch --replicates -1": lambda w: _branch(w, "--replicates", "-1"),
    "calibration --n-samples 1000000000": lambda w: _calibration(w, "--n-samples", "1000000000"),
    "calibration on a log without predictions": lambda w: _calibration(w),
    "sweep --workers 100000": lambda w: _sweep(w, "--workers", "100000"),
    "counterfactual --workers 100000": lambda w: _counterfactual(w, "--workers", "100000"),
    "counterfactual --replicates 1000000000": lambda w: _counterfactual(
        w, "--replicates", "1000000000"
    ),
    "counterfactual --steps ''": lambda w: _counterfactual(w, "--steps", ""),
    "counterfactual --steps cov>=2": lambda w: _counterfactual(w, "--steps", "cov>=2"),
    "counterfactual --steps cov>=nan": lambda w: _counterfactual(w, "--steps", "cov>=nan"),
    "counterfactual --steps cov>=-1": lambda w: _counterfactual(w, "--steps", "cov>=-1"),
    "counterfactual --steps -1": lambda w: _counterfactual(w, "--steps", "-1"),
    "counterfactual --steps 1,1": lambda w: _counterfactual(w, "--steps", "1,1"),
    "counterfactual --steps 1,,2": lambda w: _counterfactual(w, "--steps", "1,,2"),
    "envs import --at nan": lambda w: _import(w, "--at", "nan"),
    "envs import --at inf": lambda w: _import(w, "--at", "inf"),
    "study on a folder without logs": _study_without_logs,
    "20000-deep block YAML map": _nested_block_yaml,
}
"""Every bad input of the issue's list, by a short name."""
