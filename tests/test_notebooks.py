"""The notebooks: each .ipynb is paired with its jupytext percent script and runs clean.

Executed with nbclient on the committed sweep fixture (the `notebooks` extra, which `make
test` installs); together they take well under 30 s.
"""

from __future__ import annotations

import os
from pathlib import Path

import jupytext
import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
NAMES = ("sweep_analysis", "one_run")


def _sources(nb: nbformat.NotebookNode) -> list[tuple[str, str]]:
    return [(c.cell_type, c.source.strip()) for c in nb.cells]


def test_every_notebook_is_listed_and_paired() -> None:
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb")) == sorted(NAMES)
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.py")) == sorted(NAMES)
    for name in NAMES:
        script = jupytext.read(NOTEBOOKS / f"{name}.py")
        notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
        assert _sources(script) == _sources(notebook), f"{name}: run jupytext --sync"
        assert all(not c.get("outputs") for c in notebook.cells if c.cell_type == "code")


def _run(name: str) -> nbformat.NotebookNode:
    notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    # The kernel imports this checkout's packages, as the test process does.
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    )
    client = NotebookClient(
        notebook, timeout=120, kernel_name="python3", resources={"metadata": {"path": NOTEBOOKS}}
    )
    client.execute()
    return notebook


def _text(nb: nbformat.NotebookNode) -> str:
    parts = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            parts.append(out.get("text", ""))
            parts.append(out.get("data", {}).get("text/plain", ""))
    return "\n".join(parts)


def _images(nb: nbformat.NotebookNode) -> int:
    return sum("image/png" in out.get("data", {}) for c in nb.cells for out in c.get("outputs", []))


@pytest.mark.slow
def test_sweep_notebook_shows_table_ii_fig_5_and_the_metric_comparison() -> None:
    nb = _run("sweep_analysis")
    text = _text(nb)
    assert "| two_rooms |" in text and "3/3" in text  # Table II: 3 of 3 trials finished
    assert "excluded runs: 0" in text
    assert "decisions with a goal, from 21 runs" in text
    assert "kendall_tau" in text and "spearman_rho" in text and "p_holm" in text
    assert _images(nb) == 3  # Fig. 5, agreement, rank correlation


@pytest.mark.slow
def test_one_run_notebook_steps_through_the_decisions() -> None:
    nb = _run("one_run")
    text = _text(nb)
    assert "two_rooms, PI_m, seed 1: finished" in text
    assert "previous_goal_end" in text and "goal_frontier" in text
    assert _images(nb) == 1
