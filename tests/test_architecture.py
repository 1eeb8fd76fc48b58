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


RECORDER_MAY_IMPORT = {
    "explorer.records",  # the record types: everything a sink needs is in them
    "explorer.registry",  # the metric list (numba-free)
    "explorer.errors",
    "explorer.mapping.grid",  # GridGeometry, a field of RunStart (numba-free)
}


def test_recorder_uses_only_explorer_record_types() -> None:
    seen: set[str] = set()
    for path, names in _imports("recorder").items():
        tops = {_top(n) for n in names}
        assert not tops & {"analysis", "explog"}, path
        assert "explorer" not in names, path  # `import explorer` would hide what is used
        for n in names:
            if _top(n) == "explorer":
                assert n in RECORDER_MAY_IMPORT, (path, n)
                seen.add(n)
    assert "explorer.records" in seen


def test_recorder_loads_no_numba_and_no_torch() -> None:
    """Every recorder module, imported in a fresh interpreter, loads neither (nor explorer's
    compiled modules)."""
    import json
    import subprocess
    import sys

    modules = sorted(
        p.relative_to(ROOT).with_suffix("").as_posix().replace("/", ".").removesuffix(".__init__")
        for p in (ROOT / "recorder").rglob("*.py")
        if not p.name.endswith("_pb2.py") and p.name != "__main__.py"
    )
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr
    loaded = set(json.loads(out.stdout))
    assert "recorder.rrd_writer" in loaded and "recorder.mcap_writer" in loaded
    assert not {m for m in loaded if _top(m) in ("numba", "torch")}
    ours = {m for m in loaded if _top(m) == "explorer"}
    assert ours <= RECORDER_MAY_IMPORT | {"explorer", "explorer.mapping"}, ours


def test_polars_only_in_analysis() -> None:
    for pkg in ("explorer", "recorder", "explog"):
        for path, names in _imports(pkg).items():
            assert "polars" not in {_top(n) for n in names}, path


def test_no_file_refers_to_a_path_outside_the_repository() -> None:
    """A clean clone holds nothing beside the repository: code and docs cite docs/method.md,
    tests read their own copies of data (tests/data/)."""
    import re

    outside = re.compile(
        "|".join(["SP" + "EC section", r"SP" + r"EC\.md", r"\.\./shared/", "/wo" + "rk/"])
    )
    skip = {".git", ".venv", "runs", "cache", "__pycache__", "node_modules"}
    suffixes = {".py", ".md", ".toml", ".txt", ".cfg", ".yaml", ".yml", ".json", ".ipynb", ".tex"}
    found = []
    scanned = 0
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if skip & set(rel.parts) or not path.is_file():
            continue
        if path.suffix not in suffixes and path.name != "Makefile":
            continue
        scanned += 1
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if outside.search(line):
                found.append(f"{rel}:{n}: {line.strip()}")
    assert not found, "\n".join(found)
    assert scanned > 100 and (ROOT / "docs" / "method.md").is_file()
