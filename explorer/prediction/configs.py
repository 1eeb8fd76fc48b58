"""Named training configurations: the paper's, the one shipped for two CPU cores, and a
half-width student distilled from it (``half``).

``paper`` is the paper's section III-A exactly (256 x 256 input, ResNet-18 widths, batch 128,
100 epochs, lr 1e-3, weight decay 3e-5, dropout 0.2, random flips). ``cpu`` is what
``datasets/models/unet_cpu.safetensors`` was trained with; its deviations from ``paper`` are
listed in :data:`CPU_DEVIATIONS` (and in the model card). The decoder widths of both (the paper
does not give them) are the usual U-Net/ResNet choice of halving per level.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from explorer.errors import InputError
from explorer.prediction.model import ModelConfig


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings of ``explog train``."""

    batch_size: int = 128
    """Samples per optimiser step."""
    epochs: int = 100
    """Passes over the training split."""
    lr: float = 1e-3
    """AdamW learning rate."""
    weight_decay: float = 3e-5
    """AdamW (decoupled) weight decay."""
    flips: bool = True
    """Random horizontal and vertical flips of every training sample."""
    lr_schedule: str = "constant"
    """"constant" (the paper states no schedule) or "cosine" (per step, to 0 at the end)."""
    seed: int = 0
    """Seeds initialisation, shuffling, flips and dropout masks (one SeedSequence child each)."""
    teacher: str = ""
    """Distillation: weights of a teacher network (e.g. the shipped ``cpu`` model) whose
    prediction at dropout's expectation (what its MC mean estimates) over each training
    sample's area is part of the target; "" trains on the ground truth alone."""
    teacher_weight: float = 0.5
    """With a teacher: target = teacher_weight * teacher mean + (1 - teacher_weight) * label."""

    def __post_init__(self) -> None:
        for name in ("batch_size", "epochs"):
            value = getattr(self, name)
            if not isinstance(value, int) or value <= 0:
                raise InputError(f"TrainConfig.{name} must be a positive integer, got {value!r}")
        if self.lr_schedule not in ("constant", "cosine"):
            raise InputError(
                f"TrainConfig.lr_schedule must be constant or cosine, got {self.lr_schedule!r}"
            )
        if not (0.0 <= self.teacher_weight <= 1.0):
            raise InputError(
                f"TrainConfig.teacher_weight must lie in [0, 1], got {self.teacher_weight!r}"
            )
        if not self.lr > 0 or self.weight_decay < 0:
            raise InputError(
                "TrainConfig needs lr > 0 and weight_decay >= 0, "
                f"got {self.lr}, {self.weight_decay}"
            )


@dataclass(frozen=True)
class ExperimentConfig:
    """A named (model, training) pair."""

    name: str
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict[str, Any]) -> ExperimentConfig:
        return ExperimentConfig(
            name=str(data["name"]),
            model=ModelConfig(**data["model"]),
            train=TrainConfig(**data["train"]),
        )


PAPER = ExperimentConfig(name="paper")

CPU = ExperimentConfig(
    name="cpu",
    model=ModelConfig(
        input_size=160,
        encoder_widths=(32, 64, 128, 256),
        decoder_widths=(128, 64, 32, 16, 16),
    ),
    train=TrainConfig(batch_size=32, epochs=3, lr_schedule="cosine"),
)

CPU_DEVIATIONS = (
    "input: the central 160 x 160 of the stored 256 x 256 crop (same centre cell, same 80 x 80 "
    "area), for 0.39x the compute",
    "widths: ResNet-18 stages of 32/64/128/256 channels instead of 64/128/256/512 (same depth), "
    "decoder 128/64/32/16/16 instead of 256/128/64/32/16",
    "batch 32 instead of 128 (more steps per epoch on a small dataset)",
    "3 epochs instead of 100 (at the paper's dataset size, about 45 minutes of this 2-core CPU)",
    "cosine learning-rate decay from 1e-3 to 0 over the run (the paper states none), since "
    "3 epochs at a constant rate end far from a minimum",
)

HALF = ExperimentConfig(
    name="half",
    model=ModelConfig(
        input_size=160,
        encoder_widths=(16, 32, 64, 128),
        decoder_widths=(64, 32, 16, 8, 8),
    ),
    train=TrainConfig(
        batch_size=32,
        epochs=5,
        lr_schedule="cosine",
        teacher="datasets/models/unet_cpu.safetensors",
        teacher_weight=0.5,
    ),
)
"""The ``cpu`` network at half its widths, distilled from the ``cpu`` weights (targets: half
the teacher at dropout's expectation, half the labels) on a small set of generated plans: the
smaller network that issue 27 needs for the 3x target on env3/env4 (the encoder alone of
``cpu`` is over that budget there). Trained and measured, not shipped: Table I F1 0.04-0.09
below ``cpu``'s, and 6.9 ms per frontier, still over the env3/env4 budgets
(datasets/models/MODEL_CARD.md, section fast); ``prediction.model = fast`` uses the ``cpu``
weights."""

HALF_DEVIATIONS = (
    "input 160 x 160 of the 256 x 256 crop, as cpu",
    "widths: half of cpu's, ResNet-18 stages of 16/32/64/128 channels, decoder 64/32/16/8/8",
    "distilled: target = 0.5 x the cpu model's prediction at dropout's expectation + 0.5 x "
    "the label, on a "
    "distillation set of generated plans (seeds from 100000, the training range)",
    "batch 32, cosine learning-rate decay from 1e-3 to 0 (as cpu), epochs over a small set",
)

PRESETS = {"paper": PAPER, "cpu": CPU, "half": HALF}


def preset(name: str) -> ExperimentConfig:
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(
            f"unknown training configuration {name!r}; choose one of {', '.join(PRESETS)}"
        ) from None
