"""Issue 26: the reliability campaign's damaged-log part in make test (over 300 copies,
splices into cut and complete logs included): no traceback, no hang, no silently wrong read.
The whole campaign (CLI commands, subprocesses, kills, sweep resume) is ``python -m
tests.reliability``; ``--quick`` runs this in-process part."""

from __future__ import annotations

import pytest

from tests.reliability.hardening import damage_campaign


def test_damaged_and_spliced_logs_are_refused_or_read_exactly() -> None:
    counts = damage_campaign(scale=1)
    assert sum(counts.copies.values()) >= 300, counts.copies
    assert counts.copies["splice"] >= 90
    assert counts.bad() == {"traceback": 0, "hang": 0, "wrong": 0}, counts.outcomes


def test_one_command_runs_both_campaigns(monkeypatch, capsys) -> None:
    """``python -m tests.reliability`` runs the reference-log campaign and the hardening one
    (``--quick``: the latter's in-process part only) and exits 1 on any problem."""
    from tests.reliability import __main__ as entry

    calls: list[tuple[str, object]] = []
    monkeypatch.setattr(entry, "run_damage", lambda scale: calls.append(("damage", scale)))
    monkeypatch.setattr(entry, "run_kills", lambda: calls.append(("kills", None)))
    monkeypatch.setattr(entry, "run_bad_inputs", lambda: calls.append(("bad", None)))
    monkeypatch.setattr(entry, "format_campaign", lambda *parts: "reference part")
    problems = {"reference": 0}
    monkeypatch.setattr(entry, "campaign_problems", lambda *parts: problems["reference"])

    def hardening(*, full: bool, ray: bool, scale: int) -> tuple[list[str], int]:
        calls.append(("hardening", (full, ray, scale)))
        return ["hardening part"], 0

    monkeypatch.setattr(entry, "run_hardening", hardening)
    assert entry.main([]) == 0
    assert calls == [("damage", 1), ("kills", None), ("bad", None), ("hardening", (True, False, 1))]
    out = capsys.readouterr().out
    assert "reference part" in out and "hardening part" in out
    assert out.rstrip().splitlines()[-1].startswith("campaign: 0 problems in ")
    calls.clear()
    problems["reference"] = 2
    assert entry.main(["--ray", "--scale", "2"]) == 1
    assert calls[-1] == ("hardening", (True, True, 2))
    assert "campaign: 2 problems" in capsys.readouterr().out
    calls.clear()
    assert entry.main(["--quick"]) == 0
    assert calls == [("hardening", (False, False, 1))]
    with pytest.raises(SystemExit) as refused:
        entry.main(["--quick", "--ray"])
    assert refused.value.code == 2
