"""Outputs are replaced, never erased (docs/method.md section 9.4): per command, the user's
files in the output folder survive, the old output survives a failed run, the input survives,
and ``--out`` that is the working directory, the home directory or ``/`` is refused."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from explog.cli import app
from explorer.errors import InputError
from recorder.outputs import StagedFolder, check_out

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
TWO_ROOMS = DATA / "two_rooms.json"
LOG = ROOT / "datasets" / "reference_logs" / "two_rooms_PI_m_s0_all.mcap"
runner = CliRunner()


def _cli(*args: str | Path) -> tuple[int, str]:
    result = runner.invoke(app, [str(a) for a in args])
    return result.exit_code, result.output


def _refused(code: int, output: str, *words: str) -> bool:
    lines = [ln for ln in output.strip().splitlines() if ln.strip()]
    return (
        code == 2
        and len(lines) == 1
        and lines[0].startswith("explog: error:")
        and all(w in output for w in words)
    )


def _tree(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (hidden ones too) -> sha256 of its bytes."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def parent(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short I_v run on the two-room plan, written inline (the branch tests' parent)."""
    from explog import service

    config = service.build_config(TWO_ROOMS, "I_v", 0)
    out = tmp_path_factory.mktemp("parent") / "run"
    return service.run_experiment(config, out, rrd=False, background=False).mcap_path


# -- the rule ------------------------------------------------------------------------------


def test_check_out_refuses_inputs_cwd_home_and_root(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = tmp_path / "d" / "run.mcap"
    log.parent.mkdir()
    log.write_bytes(b"x")
    monkeypatch.chdir(tmp_path / "d")
    monkeypatch.setenv("HOME", str(tmp_path))
    for out, says in (
        (log, "would replace the input"),
        (log.parent, "working directory"),
        (Path("."), "working directory"),
        (tmp_path, "home directory"),
        (Path("/"), "filesystem root"),
    ):
        with pytest.raises(InputError, match=says):
            check_out(out, inputs=[log])
    with pytest.raises(InputError, match="contains the input"):
        check_out(tmp_path / "e", inputs=[tmp_path / "e" / "sub" / "plan.json"])
    assert check_out(tmp_path / "other", inputs=[log]) == tmp_path / "other"
    assert check_out(log.parent / "sub", inputs=[log, None]) == log.parent / "sub"


def test_staged_folder_replaces_only_its_own_files_and_only_when_complete(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    out.mkdir()
    (out / "a").write_text("old")
    owned = {"a", "b"}
    with pytest.raises(InputError, match="--overwrite"):
        StagedFolder(out, owned=owned, overwrite=False)
    with (
        pytest.raises(RuntimeError, match="boom"),
        StagedFolder(out, owned=owned, overwrite=True) as path,
    ):
        path.mkdir()
        (path / "a").write_text("new")
        raise RuntimeError("boom")
    assert _tree(tmp_path) == {"bag/a": hashlib.sha256(b"old").hexdigest()}  # no leftovers
    with StagedFolder(out, owned=owned, overwrite=True) as path:
        path.mkdir()
        (path / "b").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
    assert sorted(p.name for p in out.iterdir()) == ["b"]
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="notes.txt"):
        StagedFolder(out, owned=owned, overwrite=True)
    assert (out / "notes.txt").read_text() == "mine" and (out / "b").read_text() == "new"


# -- export ros2 -----------------------------------------------------------------------------


def test_export_ros2_never_erases(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = tmp_path / "bag"
    assert _cli("export", "ros2", LOG, "--out", bag)[0] == 0
    first = _tree(bag)
    assert sorted(first) == ["bag.mcap", "metadata.yaml"]
    # A bag folder holding the user's file: refused, nothing touched.
    (bag / "notes.txt").write_text("mine")
    before = _tree(tmp_path)
    assert _refused(*_cli("export", "ros2", LOG, "--out", bag, "--overwrite"), "notes.txt")
    assert _tree(tmp_path) == before
    (bag / "notes.txt").unlink()
    # A failed export (not a log) keeps the old bag whole.
    not_a_log = tmp_path / "x.mcap"
    not_a_log.write_bytes(b"not an mcap")
    code, _ = _cli("export", "ros2", not_a_log, "--out", bag, "--overwrite")
    assert code == 2 and _tree(bag) == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "x.mcap"]
    # The input survives: --out its own folder, or an ancestor of it, is refused.
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(LOG, logs / "run.mcap")
    for out in (logs, tmp_path):
        assert _refused(*_cli("export", "ros2", logs / "run.mcap", "--out", out, "--overwrite"))
    assert (logs / "run.mcap").read_bytes() == LOG.read_bytes()
    # Overwriting a bag of its own files works (and leaves no staging folder).
    assert _cli("export", "ros2", LOG, "--out", bag, "--overwrite")[0] == 0
    assert sorted(_tree(bag)) == ["bag.mcap", "metadata.yaml"]
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]
    monkeypatch.chdir(logs)
    monkeypatch.setenv("HOME", str(tmp_path))
    for out in (".", str(tmp_path), "/"):
        assert _refused(*_cli("export", "ros2", LOG, "--out", out, "--overwrite"))
    assert (logs / "run.mcap").read_bytes() == LOG.read_bytes()


# -- run -------------------------------------------------------------------------------------


def test_run_failure_keeps_the_old_run_and_the_users_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "d"
    out.mkdir()
    shutil.copy(LOG, out / "run.mcap")
    (out / "run.rrd").write_bytes(b"old recording")
    (out / "notes.txt").write_text("mine")
    before = _tree(out)
    # The rollout fails after the writer opened (a field of view too narrow to trace).
    code, output = _cli(
        "run", "--env", TWO_ROOMS, "--method", "I_v", "--out", out, "--overwrite",
        "--no-progress", "--no-rrd", "--sensor.fov-rad", "1e-300",
    )  # fmt: skip
    assert code == 2, output
    assert _tree(out) == before  # old run whole, nothing under a final name, no .partial
    # --from the old run itself into its own folder: refused, the input survives.
    code, output = _cli(
        "run", "--env", TWO_ROOMS, "--from", out / "run.mcap", "--out", out, "--overwrite"
    )
    assert _refused(code, output, "input") and _tree(out) == before
    monkeypatch.chdir(out)
    assert _refused(*_cli("run", "--env", TWO_ROOMS, "--out", ".", "--overwrite"), "working")
    assert _tree(out) == before


def test_writers_discard_a_failed_run_and_keep_the_old_one(tmp_path: Path) -> None:
    from recorder import BackgroundRunWriter, RunWriter, read_log

    records = list(read_log(LOG).records())
    for writer_type in (RunWriter, BackgroundRunWriter):  # the child removes its own files
        out = tmp_path / writer_type.__name__
        out.mkdir()
        shutil.copy(LOG, out / "run.mcap")
        (out / "run.rrd").write_bytes(b"old recording")
        before = _tree(out)
        writer = writer_type(out, name="run", rrd=False, overwrite=True)
        for record in records[:5]:
            writer.write(record)
        writer.close(keep=False)
        assert _tree(out) == before, writer_type
    # A complete run replaces the old log and its stale .rrd, only at close.
    writer = RunWriter(out, name="run", rrd=False, overwrite=True)
    for record in records:
        writer.write(record)
    assert _tree(out).items() >= before.items()  # the old run whole until the close
    writer.close()
    assert sorted(_tree(out)) == ["run.mcap"]
    assert read_log(out / "run.mcap").summary == read_log(LOG).summary


# -- branch ----------------------------------------------------------------------------------


def test_branch_never_over_its_parent_and_keeps_the_users_files(
    parent: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "D"
    folder.mkdir()
    shutil.copy(parent, folder / "run.mcap")
    (folder / "notes.txt").write_text("mine")
    before = _tree(folder)
    for out in (folder, tmp_path):
        code, output = _cli(
            "branch", folder / "run.mcap", "--at-step", "1", "--out", out, "--overwrite"
        )
        assert _refused(code, output, "input"), output
    assert _tree(folder) == before
    out = tmp_path / "B"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    shutil.copy(parent, out / "run.mcap")
    (out / "run.rrd").write_bytes(b"old recording")
    n = len(__import__("recorder").read_log(parent).steps)
    args = ["branch", parent, "--at-step", str(n - 1), "--out", out, "--no-rrd"]
    assert _refused(*_cli(*args), "--overwrite")
    code, output = _cli(*args, "--method", "nope", "--overwrite")  # fails: old run stays
    assert code == 2 and (out / "run.mcap").read_bytes() == parent.read_bytes()
    code, output = _cli(*args, "--overwrite")
    assert code == 0, output
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "run.mcap"]
    assert (out / "notes.txt").read_text() == "mine"


# -- envs import -----------------------------------------------------------------------------


def test_envs_import_never_over_its_source(tmp_path: Path) -> None:
    png = DATA / "grids" / "two_rooms.png"
    folder = tmp_path / "maps"
    folder.mkdir()
    source = folder / "m.pgm"
    source.write_bytes(png.read_bytes())  # a PGM/PNG source whose pair .pgm is itself
    (folder / "notes.txt").write_text("mine")
    before = _tree(folder)
    for out in (folder / "m.yaml", source):
        code, output = _cli("envs", "import", source, "--resolution-m", "0.05", "--out", out)
        assert _refused(code, output, "input"), output
    assert _tree(folder) == before
    out = folder / "two.yaml"
    ok = ("envs", "import", png, "--resolution-m", "0.05", "--out", out)
    assert _cli(*ok)[0] == 0
    first = _tree(folder)
    (folder / "two.yaml").unlink()
    assert _refused(*_cli(*ok), "two.pgm", "--overwrite")  # the .pgm alone needs it too
    assert _cli(*ok, "--overwrite")[0] == 0 and _tree(folder) == first
    code, _ = _cli(*ok, "--overwrite", "--drop-slivers-m", "1e9")  # fails: old pair stays
    assert code == 2 and _tree(folder) == first
    assert "notes.txt" in _tree(folder)


def test_import_and_info_say_what_a_path_is(tmp_path: Path) -> None:
    import os

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    folder = tmp_path / "dir"
    folder.mkdir()
    out = tmp_path / "out" / "m.yaml"
    assert _refused(*_cli("info", folder), "is a directory")
    assert _refused(*_cli("info", fifo), "is not a regular file")
    assert _refused(*_cli("envs", "import", fifo, "--out", tmp_path / "m.yaml"), "not a regular")
    assert _refused(*_cli("envs", "import", folder, "--out", tmp_path / "m.yaml"), "directory")
    code, output = _cli("run", "--env", TWO_ROOMS, "--from", fifo, "--out", out.parent)
    assert _refused(code, output, "is not a regular file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "fifo"]


# -- resumable roots and reports --------------------------------------------------------------


@pytest.mark.parametrize(
    "command",
    [
        ("sweep", "--env", "{plan}", "--methods", "I_v", "--seeds", "0"),
        ("counterfactual", "{log}"),
        ("dataset", "build", "--plans", "{plans}", "--train-plans", "0", "--val-plans", "0"),
        ("analyze", "{logs}"),
        ("study", "{logs}"),
        ("calibration", "{log}"),
        ("curves", "{logs}"),
    ],
    ids=lambda c: " ".join(c[:2]) if c[0] == "dataset" else c[0],
)
def test_roots_and_reports_refuse_an_out_around_their_input(
    command: tuple[str, ...], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    logs = tmp_path / "logs"
    (logs / "plans").mkdir(parents=True)
    shutil.copy(LOG, logs / "run.mcap")
    shutil.copy(TWO_ROOMS, logs / "plans" / "two_rooms.json")
    (logs / "notes.txt").write_text("mine")
    values = {
        "log": str(logs / "run.mcap"),
        "logs": str(logs),
        "plan": str(logs / "plans" / "two_rooms.json"),
        "plans": str(logs / "plans"),
    }
    args = [a.format(**values) for a in command]
    before = _tree(tmp_path)
    code, output = _cli(*args, "--out", tmp_path)
    assert _refused(code, output, "contains the input"), output
    monkeypatch.chdir(logs)  # --out . : the working directory, which holds the input too
    code, output = _cli(*args, "--out", ".")
    assert _refused(code, output, "working directory"), output
    assert _tree(tmp_path) == before
