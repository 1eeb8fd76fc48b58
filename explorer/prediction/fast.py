"""Fast MC-dropout decoder: the same numbers as n_s full forward passes, far less work.

Every step below is exact (equal to the plain forward pass up to float rounding):

1. The encoder has no dropout and BN in eval mode is fixed: run it once per frontier.
2. The first decoder block sees only encoder features, so its output before dropout is the same
   for every pass: compute it once per frontier, then apply the n_s masks.
3. Eval-mode BN is an affine map: fold it into the preceding convolution.
4. The first convolution of a block is linear in its concatenated input, conv(cat(u, s)) =
   conv_u(u) + conv_s(s): the skip half is computed once per frontier and added to every pass.
5. A 3x3 convolution of a nearest-upsampled map equals four 2x2 convolutions of the
   low-resolution map, one per output phase (2.25x fewer multiply-adds), each written to its
   stride-2 sub-grid. Zero padding of the upsampled map at the image border is zero padding
   of the low-resolution map, so borders stay exact.
6. Only the window of cells the central area depends on is computed at each level; zero
   padding is applied only where a window reaches the image border.
7. Frontiers are decoded in small chunks so that the working set stays in cache.

The encoder (:func:`encode_fast`) is the model's own, except for its 3x3 stride-2 max pool:
a maximum is exact in any order, so it is taken as a max over three rows and then three
columns of strided views (-inf padding, as ``max_pool2d`` pads), about 7x faster on one
core than ``max_pool2d`` (which computes indices on CPU even without gradients). A test
checks it bit for bit against ``model.encoder``.

Two pure rearrangements (``combined=True``, the default) make it cheaper without changing a
bit (a test compares both settings bit for bit):

- the four phase convolutions of a block are one convolution with the four phases' kernels
  stacked as 4C output channels (each output channel is reduced over the same inputs in the
  same order, so the values are the same; oneDNN blocks 64 output channels far better than 16);
- the four phases are interleaved into the upsampled grid by one copy through a strided view
  of that convolution's output, instead of four stride-2 writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from explorer.prediction.model import DecoderBlock, UNet

# Output phase a of a nearest x2 upsampling followed by a 3x3 kernel: which of the kernel's
# three taps (rows) fall on low-resolution offsets (-1, 0) for a = 0 and (0, +1) for a = 1.
_PHASE_TAPS = torch.tensor(
    [[[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]], [[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]]
)  # (2 phases, 2 low-res taps, 3 kernel taps)


@dataclass(frozen=True)
class FoldedBlock:
    """A decoder block with BN folded in and its first convolution split and polyphased."""

    phase_kernels: torch.Tensor  # (4, C, C_up, 2, 2), phase (a, b) at index 2a + b
    stacked_kernels: torch.Tensor  # (4C, C_up, 2, 2): the same kernels, phase-major
    skip_weight: torch.Tensor | None  # (C, C_skip, 3, 3)
    bias1: torch.Tensor  # (C,)
    weight2: torch.Tensor  # (C, C, 3, 3)
    bias2: torch.Tensor  # (C,)


def _bn_scale_shift(bn: torch.nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    assert bn.running_var is not None and bn.running_mean is not None
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    return scale, bn.bias - bn.running_mean * scale


@torch.no_grad()
def fold_block(block: DecoderBlock) -> FoldedBlock:
    s1, t1 = _bn_scale_shift(block.conv1.bn)
    s2, t2 = _bn_scale_shift(block.conv2.bn)
    w1 = block.conv1.conv.weight * s1[:, None, None, None]
    w_up = w1[:, : block.c_up]
    taps = _PHASE_TAPS.to(w1)
    phases = [
        torch.einsum("pi,ocij,qj->ocpq", taps[a], w_up, taps[b]) for a in (0, 1) for b in (0, 1)
    ]
    stacked = torch.stack(phases)
    return FoldedBlock(
        phase_kernels=stacked,
        stacked_kernels=stacked.reshape(-1, *stacked.shape[2:]).contiguous(),
        skip_weight=w1[:, block.c_up :].contiguous() if block.c_skip else None,
        bias1=t1,
        weight2=block.conv2.conv.weight * s2[:, None, None, None],
        bias2=t2,
    )


def max_pool_3x3_s2(x: torch.Tensor) -> torch.Tensor:
    """``F.max_pool2d(x, 3, stride=2, padding=1)`` exactly, as separable maxima of views."""
    h, w = x.shape[-2:]
    oh, ow = (h - 1) // 2 + 1, (w - 1) // 2 + 1
    p = F.pad(x, (1, 1, 1, 1), value=float("-inf"))
    rows = torch.maximum(
        torch.maximum(p[..., 0 : 2 * oh - 1 : 2, :], p[..., 1 : 2 * oh : 2, :]),
        p[..., 2 : 2 * oh + 1 : 2, :],
    )
    return torch.maximum(
        torch.maximum(rows[..., 0 : 2 * ow - 1 : 2], rows[..., 1 : 2 * ow : 2]),
        rows[..., 2 : 2 * ow + 1 : 2],
    )


@torch.no_grad()
def encode_fast(model: UNet, x: torch.Tensor) -> list[torch.Tensor]:
    """``model.encoder(x)`` bit for bit, with the max pool of :func:`max_pool_3x3_s2`."""
    pool = model.encoder.pool
    settings = (pool.kernel_size, pool.stride, pool.padding, pool.dilation, pool.ceil_mode)
    assert settings == (3, 2, 1, 1, False), f"encode_fast assumes the 3x3/2 pool, got {settings}"
    return model.encoder(x, pool=max_pool_3x3_s2)


def fast_windows(model: UNet) -> list[tuple[int, int]]:
    """Output window ``[lo, hi)`` (rows = cols) of each decoder block, deepest first."""
    size = model.config.input_size
    lo, hi = model.config.area_start, model.config.area_start + model.config.area_size
    windows = [(lo, hi)]  # the last block; the head is 1x1
    for _ in range(len(model.decoder) - 1):
        mid_lo, mid_hi = max(lo - 1, 0), min(hi + 1, size)  # conv2 input
        i_lo, i_hi = mid_lo // 2, math.ceil(mid_hi / 2)  # low-res rows of the phases
        size //= 2
        lo, hi = max(i_lo - 1, 0), min(i_hi + 1, size)
        windows.append((lo, hi))
    return windows[::-1]


def _window(x: torch.Tensor, x_lo: int, need_lo: int, need_hi: int, size: int) -> torch.Tensor:
    """Rows/cols [need_lo, need_hi) of window x (starting at x_lo), zeros outside [0, size)."""
    lo, hi = max(need_lo, 0), min(need_hi, size)
    xs = x[:, :, lo - x_lo : hi - x_lo, lo - x_lo : hi - x_lo]
    pad_lo, pad_hi = lo - need_lo, need_hi - hi
    if pad_lo or pad_hi:
        xs = F.pad(xs, (pad_lo, pad_hi, pad_lo, pad_hi))
    return xs


def _block(
    fb: FoldedBlock,
    prev: torch.Tensor,
    prev_lo: int,
    skip: torch.Tensor | None,
    out_lo: int,
    out_hi: int,
    size: int,
    combined: bool = True,
) -> torch.Tensor:
    """Block output (after ReLU, before dropout) on [out_lo, out_hi) of a level of side size.

    ``prev`` has P x F rows (pass-major), ``skip`` F rows. ``combined``: see the module doc.
    """
    mid_lo, mid_hi = max(out_lo - 1, 0), min(out_hi + 1, size)
    i_lo, i_hi = mid_lo // 2, math.ceil(mid_hi / 2)
    n = i_hi - i_lo
    low = _window(prev, prev_lo, i_lo - 1, i_hi + 1, size // 2)
    # Each phase lands on its own stride-2 sub-grid of the even-aligned window [2 i_lo, 2 i_hi).
    c_out = fb.bias1.shape[0]
    phase_bias = None if skip is not None else fb.bias1
    low = low.contiguous()
    if combined:
        # All four phases as one conv (4C channels, phase-major), over the whole window.
        bias4 = None if phase_bias is None else phase_bias.repeat(4)
        full = F.conv2d(low, fb.stacked_kernels, bias4)
        # y[., c, 2i + a, 2j + b] = full[., (2a + b) C + c, i + a, j + b]: one strided view.
        s_b, s_c, s_h, s_w = full.stride()
        view = full.as_strided(
            (full.shape[0], c_out, n, 2, n, 2),
            (s_b, s_c, s_h, 2 * c_out * s_c + s_h, s_w, c_out * s_c + s_w),
        )
        y = view.reshape(full.shape[0], c_out, 2 * n, 2 * n)
    else:
        y = prev.new_empty((prev.shape[0], c_out, 2 * n, 2 * n))
        for a in (0, 1):
            for b in (0, 1):
                # A 2x2 conv over the whole window (contiguous input, ~5% extra cells) and the
                # phase's n x n part of it.
                full = F.conv2d(low, fb.phase_kernels[2 * a + b], phase_bias)
                y[:, :, a::2, b::2] = full[:, :, a : a + n, b : b + n]
    if skip is not None:
        assert fb.skip_weight is not None
        s = _window(skip, 0, 2 * i_lo - 1, 2 * i_hi + 1, size)
        ys = F.conv2d(s, fb.skip_weight, fb.bias1)
        y = y.view(-1, ys.shape[0], *y.shape[1:]).add_(ys).view(y.shape)
    y = torch.relu_(y)
    # y covers [2 i_lo, 2 i_hi), which holds conv2's input [mid_lo, mid_hi); convolve all of it
    # (contiguous input; padded only at the image border) and keep [out_lo, out_hi).
    need_lo, need_hi = min(2 * i_lo, out_lo - 1), max(2 * i_hi, out_hi + 1)
    z = F.conv2d(_window(y, 2 * i_lo, need_lo, need_hi, size), fb.weight2, fb.bias2)
    o = out_lo - need_lo - 1
    return torch.relu_(z[:, :, o : o + out_hi - out_lo, o : o + out_hi - out_lo])


@torch.no_grad()
def decode_fast(
    model: UNet,
    feats: list[torch.Tensor],
    keeps: list[torch.Tensor],
    *,
    folded: list[FoldedBlock] | None = None,
    frontiers_per_chunk: int = 2,
    combined: bool = True,
    mc_blocks: int | None = None,
) -> torch.Tensor:
    """Sigmoid outputs ``(n_s, F, A, A)`` over the area, from encoder features of F frontiers.

    keeps: per block ``(n_s, F, C_k)`` masks, as for the naive path. ``combined=False`` runs
    the four phase convolutions one by one (the same bits, slower; see the module doc).
    ``mc_blocks``: MC dropout only in the last this many decoder blocks (default: all). The
    earlier blocks apply dropout's expectation, which inverted dropout makes the identity
    (:func:`explorer.prediction.model.expectation_masks`: the naive path with those masks
    gives the same numbers), so they run once per frontier and their masks are not read.
    """
    folded = folded or [fold_block(b) for b in model.decoder]
    windows = fast_windows(model)
    n_samples, n_front = keeps[0].shape[:2]
    skips = model.skip_features(feats)
    n_blocks = len(model.decoder)
    first_mc = n_blocks - (n_blocks if mc_blocks is None else mc_blocks)
    assert 0 <= first_mc <= n_blocks, f"mc_blocks must lie in [0, {n_blocks}], got {mc_blocks}"
    scale = [1.0 / (1.0 - b.dropout.p) for b in model.decoder]
    head_w = model.head.weight[0, :, 0, 0]
    out = []
    for c0 in range(0, n_front, frontiers_per_chunk):
        fs = slice(c0, min(c0 + frontiers_per_chunk, n_front))
        size = model.config.input_size // 16
        lo, hi = windows[0]
        skip0 = skips[0]
        assert skip0 is not None
        y = _block(folded[0], feats[4][fs], 0, skip0[fs], lo, hi, size, combined)
        # Rows stay one per frontier until the first block whose masks differ between the
        # passes; from there on they are n_s * f, pass-major. The last block's masks are
        # folded into the head's weights instead (a channel contraction per pass).
        repeated = False
        for k in range(n_blocks):
            if k:
                size *= 2
                skip = skips[k]
                y = _block(
                    folded[k],
                    y,
                    windows[k - 1][0],
                    None if skip is None else skip[fs],
                    windows[k][0],
                    windows[k][1],
                    size,
                    combined,
                )
            if k < first_mc or (k == n_blocks - 1 and not repeated):
                continue  # expectation (identity), or folded into the head below
            if not repeated:
                y = y.repeat(n_samples, 1, 1, 1)  # (n_s * f, C, h, w), pass-major
                repeated = True
            keep = keeps[k][:, fs].reshape(y.shape[0], -1) * scale[k]
            y = y.mul_(keep[:, :, None, None])
        # The 1x1 head as a channel contraction: oneDNN is slow for one output channel.
        assert model.head.bias is not None
        if repeated:
            logits = torch.einsum("bchw,c->bhw", y, head_w)
            logits = logits.view(n_samples, -1, *logits.shape[1:])
        else:  # one row per frontier: the passes differ only in the last block's masks
            w = head_w.expand(n_samples, y.shape[0], -1)
            if first_mc < n_blocks:
                w = w * (keeps[-1][:, fs] * scale[-1])
            logits = torch.einsum("fchw,sfc->sfhw", y, w)
        out.append(torch.sigmoid(logits + model.head.bias[0]))
    return torch.cat(out, dim=1)
