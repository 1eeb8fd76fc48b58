"""Row labels of method variants: one method run with a non-default prediction source or model.

A run whose configuration sets a *variant field* away from its default gets its own row label,
``METHOD (TAG[, TAG...])``, e.g. ``PI_m (oracle)`` for ``prediction.source = ground_truth``.
Analysis groups by this label everywhere it grouped by method (Table II, paired statistics,
figures), so variant runs sit beside the default ones instead of being refused as a mixed
setup or pooled into one row: :func:`analysis.frames.setup_hash` leaves the variant fields out,
and weights are compared per label (:func:`analysis.aggregate.select_runs`).

Another variant is one :func:`register_variant` call (or an entry in :data:`VARIANT_FIELDS`,
like ``prediction.model = fast``, row ``PI_m (fast)``); nothing else in analysis names a
variant.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import polars as pl

from explorer import registry


@dataclass(frozen=True)
class VariantField:
    """A configuration field whose non-default values make a method's row a variant."""

    name: str
    """Dotted field name, e.g. ``prediction.source``."""
    default: Any
    """Its default value (also what a log that does not record the field had)."""
    tags: Mapping[Any, str] = field(default_factory=dict)
    """Value -> tag in the label; a value not listed is tagged with its own text."""
    fixes: Mapping[str, Any] = field(default_factory=dict)
    """Fields (dotted) that a non-default value of this one determines -> the value a default
    run logs (None: a default run does not log the field). The setup hash reads a variant
    run's as these, since they are part of what the variant is (``prediction.model = fast``
    fixes its own n_s), not another setup."""

    def tag(self, config: Mapping[str, Any]) -> str | None:
        """The tag of this field in a logged configuration, None at its default."""
        node: Any = config
        for part in self.name.split("."):
            if not isinstance(node, Mapping) or part not in node:
                return None  # not recorded: the default
            node = node[part]
        if node == self.default:
            return None
        return self.tags.get(node, str(node))


VARIANT_FIELDS: list[VariantField] = [
    VariantField("prediction.source", "network", {"ground_truth": "oracle"}),
    VariantField(
        "prediction.model",
        "cpu",
        {"fast": "fast"},
        {"prediction.n_samples": 10, "prediction.mc_dropout_blocks": None},
    ),
]
"""Fields that make variant rows, in the order their tags appear in a label."""


def register_variant(variant: VariantField) -> None:
    """Add a variant field (replacing one of the same name)."""
    VARIANT_FIELDS[:] = [v for v in VARIANT_FIELDS if v.name != variant.name] + [variant]


def variant_names() -> tuple[str, ...]:
    """Dotted names of the variant fields (left out of the setup hash)."""
    return tuple(v.name for v in VARIANT_FIELDS)


def variant_fixes(config: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """Every variant field's name -> the fields its value in ``config`` fixes (empty at the
    default), for :func:`analysis.frames.setup_hash`."""
    return {v.name: (v.fixes if v.tag(config) is not None else {}) for v in VARIANT_FIELDS}


def variant_tags(config: Mapping[str, Any]) -> tuple[str, ...]:
    """Tags of a logged configuration (``RunConfig.to_dict()``), empty for a default run."""
    return tuple(t for v in VARIANT_FIELDS if (t := v.tag(config)) is not None)


def method_label(method: str, config: Mapping[str, Any]) -> str:
    """``PI_m`` for a default run, ``PI_m (oracle)`` for one with prediction.source set, ..."""
    tags = variant_tags(config)
    return f"{method} ({', '.join(tags)})" if tags else method


def split_label(label: str) -> tuple[str, str]:
    """``"PI_m (oracle)"`` -> ``("PI_m", "oracle")``; ``"PI_m"`` -> ``("PI_m", "")``."""
    base, sep, rest = label.partition(" (")
    if sep and rest.endswith(")"):
        return base, rest[:-1]
    return label, ""


def base_method(label: str) -> str:
    """The metric of a row label."""
    return split_label(label)[0]


def display_label(label: str) -> str:
    """The paper's notation of the method, with the variant tags after it."""
    base, variant = split_label(label)
    name = registry.display_name(base)
    return f"{name} ({variant})" if variant else name


def label_key(label: str) -> tuple[int, str, str]:
    """Sort key: the registry's order of the base methods, each default row before its
    variants, unknown methods after (by name)."""
    base, variant = split_label(label)
    order = registry.names()
    return (order.index(base) if base in order else len(order), base, variant)


def sorted_labels(labels: Any) -> list[str]:
    """Labels in :func:`label_key` order, each once."""
    return sorted(set(labels), key=label_key)


def label_order(label: pl.Expr) -> pl.Expr:
    """Polars sort key of a label column (:func:`label_key` as one string)."""
    order = registry.names()
    base = label.str.split(" (").list.first()
    index = base.replace_strict({m: i for i, m in enumerate(order)}, default=len(order))
    return pl.format("{}|{}|{}", index.cast(pl.String).str.zfill(4), base, label)
