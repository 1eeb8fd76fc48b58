"""The one-way data flow of CONVENTIONS.md, checked on the import statements themselves."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = {"explorer", "recorder", "analysis", "explog"}


def _imports(package: str) -> dict[str, set[str]]:
    """file -> top-level modules it imports (absolute imports only)."""
    out: dict[str, set[str]] = {}
    for path in (ROOT / package).rglob("*.py"):
        if path.name.endswith("_pb2.py"):
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        names: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        out[str(path.relative_to(ROOT))] = names
    return out


def _top(name: str) -> str:
    return name.split(".")[0]


def test_explorer_imports_no_other_project_package() -> None:
    for path, names in _imports("explorer").items():
        assert {_top(n) for n in names} & PROJECT <= {"explorer"}, path


def test_torch_only_under_explorer_prediction_and_training() -> None:
    for pkg in ("explorer", "recorder", "analysis"):
        for path, names in _imports(pkg).items():
            if "torch" in {_top(n) for n in names}:
                assert path.startswith(("explorer/prediction/", "explorer/training/")), path


def test_prediction_runtime_imports_no_rollout_or_training() -> None:
    banned = ("explorer.rollout", "explorer.env", "explorer.training", "explorer.planning")
    for path, names in _imports("explorer").items():
        if path.startswith("explorer/prediction/"):
            for n in names:
                assert not n.startswith(banned), (path, n)


def test_mcap_and_rerun_only_in_recorder() -> None:
    for pkg in ("explorer", "analysis", "explog"):
        for path, names in _imports(pkg).items():
            tops = {_top(n) for n in names}
            assert not tops & {"mcap", "mcap_protobuf", "rerun"}, path


def test_recorder_uses_only_explorer_record_types() -> None:
    allowed = {
        "explorer.records",
        "explorer.mapping.grid",
        "explorer.errors",
        "explorer.config",
        "explorer.metrics.prediction_map",  # pure numpy: patches onto the grid, for display
    }
    for path, names in _imports("recorder").items():
        tops = {_top(n) for n in names}
        assert not tops & {"analysis", "explog"}, path
        for n in names:
            if _top(n) == "explorer":
                assert n in allowed, (path, n)


def test_polars_only_in_analysis() -> None:
    for pkg in ("explorer", "recorder", "explog"):
        for path, names in _imports(pkg).items():
            assert "polars" not in {_top(n) for n in names}, path
