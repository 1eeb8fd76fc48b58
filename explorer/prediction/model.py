"""U-Net with a hand-written ResNet-18 encoder and an MC-dropout decoder (docs/method.md section 6).

Architecture (input ``(B, 4, S, S)``, S a multiple of 32):

- encoder: ResNet-18 (7x7/2 stem, 3x3/2 max-pool, four stages of two basic blocks), first
  convolution taking the 4 input channels. Skips: stem (S/2), stage 1 (S/4), stage 2 (S/8),
  stage 3 (S/16); stage 4 (S/32) is the bottleneck.
- decoder: five blocks, each ``nearest x2 upsample -> concat skip -> (conv3x3, BN, ReLU) x 2 ->
  MC dropout``; the last block has no skip. A 1x1 convolution gives one logit per cell.

Dropout is :class:`MCDropout`: it drops whole feature channels (as ``nn.Dropout2d``) with
masks passed in by the caller, never drawn from torch's global RNG. Channel masks do not depend
on the spatial extent of a feature map, which is what lets the fast inference path
(:mod:`explorer.prediction.infer`) compute only the cells the 80 x 80 area needs and still be
exact. Dropout sits only in the decoder, so the encoder is deterministic in eval mode.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

from explorer.errors import InputError

ONEDNN_ISA = "AVX2"
"""The instruction set torch's CPU convolutions (oneDNN) are capped at. oneDNN picks its
kernels by the CPU: its AVX-512 kernels sum in another order than the AVX2 ones, so the same
weights and input give outputs that differ in the 7th digit between an AVX2 and an AVX-512
machine, and a network run's log would reproduce bit for bit only on its own kind of CPU.
oneDNN reads the cap at its first primitive, so setting it here, before any model exists, is in
time (also when torch was imported earlier). An ``ONEDNN_MAX_CPU_ISA`` already set in the
environment is kept. docs/method.md section 9."""
os.environ.setdefault("ONEDNN_MAX_CPU_ISA", ONEDNN_ISA)


@dataclass(frozen=True)
class ModelConfig:
    """Network architecture; stored in the weights file's metadata."""

    input_size: int = 256
    """Side of the square input crop in cells (centred on the frontier); a multiple of 32."""
    area_size: int = 80
    """Side of the central predicted area (mask channel, loss and output)."""
    in_channels: int = 4
    """free, occupied, unknown, predicted-area mask."""
    encoder_widths: tuple[int, int, int, int] = (64, 128, 256, 512)
    """Channels of the four ResNet-18 stages (the stem has the first stage's width)."""
    decoder_widths: tuple[int, int, int, int, int] = (256, 128, 64, 32, 16)
    """Channels of the five decoder blocks, deepest first."""
    dropout_p: float = 0.2
    """Probability that MC dropout drops a decoder channel."""

    def __post_init__(self) -> None:
        # JSON round trips give lists; keep the dataclass hashable and comparable.
        object.__setattr__(self, "encoder_widths", tuple(int(w) for w in self.encoder_widths))
        object.__setattr__(self, "decoder_widths", tuple(int(w) for w in self.decoder_widths))
        if self.input_size <= 0 or self.input_size % 32:
            raise InputError(
                f"ModelConfig.input_size must be a positive multiple of 32, got {self.input_size}"
            )
        if not (0 < self.area_size <= self.input_size) or (self.input_size - self.area_size) % 2:
            raise InputError(
                "ModelConfig.area_size must be in (0, input_size] with an even margin, "
                f"got {self.area_size} for input_size {self.input_size}"
            )
        if len(self.encoder_widths) != 4 or len(self.decoder_widths) != 5:
            raise InputError("ModelConfig needs 4 encoder_widths and 5 decoder_widths")
        if min(self.encoder_widths + self.decoder_widths) <= 0:
            raise InputError("ModelConfig widths must be positive")
        if not (0.0 <= self.dropout_p < 1.0):
            raise InputError(f"ModelConfig.dropout_p must lie in [0, 1), got {self.dropout_p}")

    @property
    def area_start(self) -> int:
        """Index of the area's first row/column inside the input crop."""
        return (self.input_size - self.area_size) // 2


class MCDropout(nn.Module):
    """Channel dropout with caller-supplied masks (on in training and at inference).

    ``forward(x, keep)``: x ``(B, C, h, w)``, keep ``(B, C)`` float of 0/1. Kept channels are
    scaled by ``1/(1-p)`` so that the expectation matches the network without dropout.
    """

    def __init__(self, channels: int, p: float) -> None:
        super().__init__()
        self.channels = channels
        self.p = p

    def forward(self, x: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        scale = 1.0 / (1.0 - self.p)
        return x * (keep * scale)[:, :, None, None]


class ConvBNReLU(nn.Module):
    """3x3 convolution (zero padding 1, no bias), batch norm, ReLU."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, 3, padding=1, bias=False)
        self.bn = nn.BatchNorm2d(c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.bn(self.conv(x)))


class BasicBlock(nn.Module):
    """ResNet basic block: two 3x3 convolutions with an identity (or 1x1 projection) shortcut."""

    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or c_in != c_out:
            self.shortcut = nn.Sequential(
                nn.Conv2d(c_in, c_out, 1, stride=stride, bias=False), nn.BatchNorm2d(c_out)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return torch.relu(y + self.shortcut(x))


class ResNet18Encoder(nn.Module):
    """Returns the features ``[stem S/2, stage1 S/4, stage2 S/8, stage3 S/16, stage4 S/32]``."""

    def __init__(self, in_channels: int, widths: tuple[int, int, int, int]) -> None:
        super().__init__()
        w0 = widths[0]
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, w0, 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(w0),
            nn.ReLU(),
        )
        self.pool = nn.MaxPool2d(3, stride=2, padding=1)
        stages = []
        c_in = w0
        for k, width in enumerate(widths):
            stride = 1 if k == 0 else 2
            stages.append(
                nn.Sequential(BasicBlock(c_in, width, stride), BasicBlock(width, width, 1))
            )
            c_in = width
        self.stages = nn.ModuleList(stages)

    def forward(
        self,
        x: torch.Tensor,
        pool: Callable[[torch.Tensor], torch.Tensor] | None = None,
    ) -> list[torch.Tensor]:
        """``pool``: a stand-in for :attr:`pool` that must give the same values (fast path)."""
        feats = [self.stem(x)]
        y = (pool or self.pool)(feats[0])
        for stage in self.stages:
            y = stage(y)
            feats.append(y)
        return feats


class DecoderBlock(nn.Module):
    """Upsample x2 (nearest), concatenate the skip, two conv-BN-ReLU, MC dropout."""

    def __init__(self, c_up: int, c_skip: int, c_out: int, p: float) -> None:
        super().__init__()
        self.c_up = c_up
        self.c_skip = c_skip
        self.conv1 = ConvBNReLU(c_up + c_skip, c_out)
        self.conv2 = ConvBNReLU(c_out, c_out)
        self.dropout = MCDropout(c_out, p)

    def forward(
        self, x: torch.Tensor, skip: torch.Tensor | None, keep: torch.Tensor
    ) -> torch.Tensor:
        x = torch.nn.functional.interpolate(x, scale_factor=2.0, mode="nearest")
        if skip is not None:
            x = torch.cat([x, skip], dim=1)
        return self.dropout(self.conv2(self.conv1(x)), keep)


class UNet(nn.Module):
    """``forward(x, keeps) -> logits (B, 1, S, S)``; keeps: one ``(B, C_k)`` mask per block."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        enc = config.encoder_widths
        dec = config.decoder_widths
        self.encoder = ResNet18Encoder(config.in_channels, enc)
        # Skip of each decoder block, deepest first: stage3, stage2, stage1, stem, none.
        skips = (enc[2], enc[1], enc[0], enc[0], 0)
        c_up = enc[3]
        blocks = []
        for c_skip, c_out in zip(skips, dec, strict=True):
            blocks.append(DecoderBlock(c_up, c_skip, c_out, config.dropout_p))
            c_up = c_out
        self.blocks = nn.ModuleList(blocks)
        self.decoder: list[DecoderBlock] = blocks  # typed view of the same modules
        self.head = nn.Conv2d(dec[-1], 1, 1)

    def skip_features(self, feats: list[torch.Tensor]) -> list[torch.Tensor | None]:
        """Skip tensor of each decoder block, deepest first (None for the last block)."""
        return [feats[3], feats[2], feats[1], feats[0], None]

    def draw_keep_masks(
        self, generator: torch.Generator, batch_shape: tuple[int, ...]
    ) -> list[torch.Tensor]:
        """One float 0/1 mask ``(*batch_shape, C_k)`` per decoder block, in block order.

        The draw order (block by block, each a single ``torch.rand``) is part of the
        determinism contract: the fast and naive inference paths consume the same masks.
        """
        keep_p = 1.0 - self.config.dropout_p
        device = self.head.weight.device
        masks = []
        for block in self.decoder:
            shape = (*batch_shape, block.dropout.channels)
            u = torch.rand(shape, generator=generator, device=generator.device)
            masks.append((u < keep_p).to(device=device, dtype=torch.float32))
        return masks

    def forward(self, x: torch.Tensor, keeps: list[torch.Tensor]) -> torch.Tensor:
        feats = self.encoder(x)
        y = feats[4]
        for block, skip, keep in zip(self.decoder, self.skip_features(feats), keeps, strict=True):
            y = block(y, skip, keep)
        out: torch.Tensor = self.head(y)
        return out


def expectation_masks(
    model: UNet, keeps: list[torch.Tensor], mc_blocks: int | None
) -> list[torch.Tensor]:
    """``keeps`` with every block before the last ``mc_blocks`` set to dropout's expectation.

    A mask filled with ``1 - p`` makes :class:`MCDropout` the identity (inverted dropout
    scales by ``1/(1-p)``): those blocks are deterministic, as in training's validation pass.
    ``mc_blocks=None``: all blocks keep MC dropout (``keeps`` unchanged).
    """
    n_blocks = len(model.decoder)
    if mc_blocks is None or mc_blocks >= n_blocks:
        return keeps
    keep_p = 1.0 - model.config.dropout_p
    first_mc = n_blocks - mc_blocks
    return [torch.full_like(k, keep_p) if i < first_mc else k for i, k in enumerate(keeps)]


@torch.no_grad()
def initialize(model: nn.Module, generator: torch.Generator) -> None:
    """Seeded initialisation (the global RNG that nn layers use is never relied on).

    Convolutions: He normal (fan_out, ReLU), as torchvision's ResNet; BN: weight 1, bias 0;
    convolution biases 0.
    """
    for mod in model.modules():
        if isinstance(mod, nn.Conv2d):
            fan_out = mod.out_channels * mod.kernel_size[0] * mod.kernel_size[1]
            std = (2.0 / fan_out) ** 0.5
            mod.weight.copy_(torch.randn(mod.weight.shape, generator=generator) * std)
            if mod.bias is not None:
                mod.bias.zero_()
        elif isinstance(mod, nn.BatchNorm2d):
            mod.weight.fill_(1.0)
            mod.bias.zero_()
