"""Every command's ``--help`` prints and exits 0 (help texts hold brackets such as
``METHOD[/SETTINGS]``, which a rich-markup renderer would take for tags and crash on)."""

from __future__ import annotations

import subprocess
import sys

import pytest
import typer

from explog.cli import app


def _command_paths() -> list[tuple[str, ...]]:
    root = typer.main.get_command(app)
    paths: list[tuple[str, ...]] = []

    def walk(cmd: object, prefix: tuple[str, ...]) -> None:
        sub = getattr(cmd, "commands", None)
        if not sub:
            paths.append(prefix)
            return
        for name, child in sorted(sub.items()):
            walk(child, (*prefix, name))

    walk(root, ())
    return paths


COMMANDS = _command_paths()


def test_the_walk_finds_the_commands() -> None:
    names = {" ".join(p) for p in COMMANDS}
    assert {"run", "sweep", "verify", "analyze", "envs generate"} <= names


@pytest.mark.parametrize("path", COMMANDS, ids=lambda p: "-".join(p))
def test_help_exits_zero(path: tuple[str, ...]) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "explog", *path, "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Usage" in proc.stdout or "usage" in proc.stdout, proc.stdout[:500]
    assert "Traceback" not in proc.stderr
