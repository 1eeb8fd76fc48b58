"""The rollout's branch seam: which configuration decides each step, and the reseeding.

A branch of a logged run re-simulates the run's prefix exactly (steps ``< at_step`` with the
parent's configuration, the same random streams) and, from the start of decision
``at_step`` on, decides with another configuration (``takeover``), or for that one decision
only and then with the parent's again (``swap``). The rollout asks :meth:`Branch.config_at`
for each decision's configuration and :meth:`Branch.reseed_at` for its reseeding, just before
the decision is computed (wherever it is computed: in the main loop or by a goal monitor that
re-decides during the previous step's pursuit).

Replicate ``r`` (``replicate`` not None) reseeds, at that moment, the streams that the run
still draws from: sensor noise, viewpoint sampling, dropout masks and the wide viewpoint
search, from ``np.random.SeedSequence(seed, spawn_key=(at_step, r)).spawn(5)`` in the
order of :data:`explorer.env.STREAMS` (the start pose child is spawned and unused). Those
spawn keys are disjoint from the run's own (``(i,)``), so no replicate repeats the parent.

Branches compose (docs/method.md section 9): the parent of a branch may itself be a branched
log, whose own :class:`Branch` is ``base``. The parent's decisions then follow ``base``'s
schedule (configurations and reseedings), and so do the branch's own outside ``at_step``
(swap) or with its ``changes`` set on top of them (takeover): a branch that changes nothing
continues its parent exactly, one that sets a method decides with it from ``at_step`` on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from explorer.config import RunConfig, with_values

BranchMode = Literal["takeover", "swap"]


@dataclass(frozen=True)
class Branch:
    """Decide from ``at_step`` on with ``config`` (takeover) or only at it (swap)."""

    at_step: int
    parent: RunConfig
    """The root run's configuration: the world, and every decision before the first branch."""
    config: RunConfig
    """The configuration of decision ``at_step``."""
    mode: BranchMode = "takeover"
    replicate: int | None = None
    base: Branch | None = None
    """The parent log's own branch (a branch of a branch), or None for a plain parent."""
    changes: tuple[tuple[str, Any], ...] = ()
    """The fields this branch sets (dotted names), set on ``base``'s configuration of every
    decision after ``at_step`` in a takeover."""

    def inherited_at(self, step: int) -> RunConfig:
        """The configuration the parent's run decided ``step`` with."""
        return self.base.config_at(step) if self.base is not None else self.parent

    def config_at(self, step: int) -> RunConfig:
        """The configuration that makes decision ``step`` (and drives its pursuit)."""
        if step < self.at_step or (self.mode == "swap" and step > self.at_step):
            return self.inherited_at(step)
        if step == self.at_step or self.base is None:
            return self.config
        return with_values(self.base.config_at(step), dict(self.changes))

    def reseed_at(self, step: int) -> tuple[int, int] | None:
        """The spawn key reseeding the streams just before decision ``step``, or None."""
        if step == self.at_step and self.replicate is not None:
            return (self.at_step, self.replicate)
        return self.base.reseed_at(step) if self.base is not None else None

    def configs(self) -> tuple[RunConfig, ...]:
        """Every configuration some decision may use (the metrics the log declares)."""
        inherited = self.base.configs() if self.base is not None else (self.parent,)
        later = [self.config]
        if self.base is not None and self.mode == "takeover":
            later += [with_values(c, dict(self.changes)) for c in inherited]
        out: list[RunConfig] = []
        for c in (*inherited, *later):
            if c not in out:
                out.append(c)
        return tuple(out)

    def levels(self) -> int:
        """1 for a branch of a plain run, 2 for a branch of a branch, ..."""
        return 1 + (self.base.levels() if self.base is not None else 0)

    @property
    def start_config(self) -> RunConfig:
        """The configuration the branched log's RunStart records: the new one for a takeover,
        the run's own for a swap (whose method is the parent's but at one decision). Of a
        branch of a branch: its parent's, with this branch's changes in a takeover (a branch
        that changes nothing is then its parent, message for message)."""
        if self.base is None:
            return self.config if self.mode == "takeover" else self.parent
        if self.mode == "swap":
            return self.base.start_config
        return with_values(self.base.start_config, dict(self.changes))
