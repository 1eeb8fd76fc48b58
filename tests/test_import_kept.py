"""`envs import` says what it kept and refuses an import that keeps (nearly) nothing: a map
whose outline has an opening, read with --outside-border."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from explog.envfiles import import_grid_report
from explorer.errors import InputError


def _leaky_map(path: Path) -> Path:
    """10 x 10 m at 0.1 m: a 0.3 m outside band, an outline with a 0.4 m opening, a room,
    and inside it a closed 1.2 m closet (the only part a leaking flood fill leaves)."""
    occ = np.zeros((100, 100), bool)
    occ[3, 3:97] = occ[96, 3:97] = True
    occ[3:97, 3] = occ[3:97, 96] = True
    occ[3, 40:44] = False  # the opening, 0.4 m
    occ[60:75, 60] = occ[60:75, 74] = True  # the closet's walls
    occ[60, 60:75] = occ[74, 60:75] = True
    np.save(path, np.where(occ, 0, 254).astype(np.uint8))
    return path


def test_a_leaking_flood_fill_is_refused_with_a_suggested_width(tmp_path: Path) -> None:
    src = _leaky_map(tmp_path / "leaky.npy")
    out = tmp_path / "m.yaml"
    with pytest.raises(InputError, match=r"--close-gaps-m [0-9.]+ \(keeps") as err:
        import_grid_report(src, out, resolution_m=0.1, outside_border=True)
    assert "2% of the source's" in str(err.value)
    assert not out.exists() and not out.with_suffix(".pgm").exists()
    width = float(str(err.value).split("--close-gaps-m ")[1].split()[0])
    assert width <= 0.5  # the smallest tried width that seals a 0.4 m opening
    plan, line = import_grid_report(
        src, out, resolution_m=0.1, outside_border=True, close_gaps_m=width
    )
    assert plan.area_m2 > 80.0
    assert "m2 free" in line and "% of the source's" in line
    share = int(line.split("% of")[0].rsplit(" ", 1)[1])
    assert 80 <= share <= 100


def test_the_cli_says_what_it_kept_and_refuses_in_one_line(tmp_path: Path) -> None:
    src = _leaky_map(tmp_path / "leaky.npy")
    explog = [sys.executable, "-m", "explog", "envs", "import", str(src), "--resolution-m", "0.1"]
    bad = subprocess.run(
        [*explog, "--outside-border", "--out", str(tmp_path / "a.yaml")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "pass --close-gaps-m" in bad.stderr
    assert not (tmp_path / "a.yaml").exists()
    ok = subprocess.run(
        [*explog, "--outside-border", "--close-gaps-m", "0.5", "--out", str(tmp_path / "b.yaml")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ok.returncode == 0, ok.stderr
    assert "m2 free" in ok.stdout and "of free-looking cells" in ok.stdout
