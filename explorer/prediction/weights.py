"""Model weights as safetensors (no pickle), with the architecture in the file's metadata.

Metadata keys (all strings, as safetensors requires):

- ``format``: :data:`WEIGHTS_FORMAT`; ``format_version``: :data:`WEIGHTS_FORMAT_VERSION`.
- ``model_config``: JSON of :class:`explorer.prediction.model.ModelConfig`.
- ``info``: JSON of free-form provenance (configuration name, data, training time).

Loading checks every one of these and every tensor's name and shape against the model the
config builds; any problem is one :class:`InputError` line.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import struct
from pathlib import Path
from typing import Any

import torch

from explorer.errors import InputError
from explorer.io import atomic_path
from explorer.paths import SHIPPED_WEIGHTS, shipped
from explorer.prediction.model import ModelConfig, UNet

WEIGHTS_FORMAT = "explog-unet-mcdropout"
WEIGHTS_FORMAT_VERSION = "1"


@dataclasses.dataclass(frozen=True)
class LoadedWeights:
    """A model built from a weights file, in eval mode, with the file's provenance."""

    model: UNet
    config: ModelConfig
    info: dict[str, Any]
    sha256: str = ""
    """sha256 (hex) of the file's bytes, the ones the model was built from."""
    pin: str = ""
    """How those bytes were checked (:data:`PINS`): ``"shipped"``, ``"sidecar"``, ``"unpinned"``."""


def save_weights(path: str | Path, model: UNet, *, info: dict[str, Any] | None = None) -> None:
    """Write the model's parameters and buffers atomically (temp name, then rename)."""
    from safetensors.torch import save_file

    path = Path(path)
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    metadata = {
        "format": WEIGHTS_FORMAT,
        "format_version": WEIGHTS_FORMAT_VERSION,
        "model_config": json.dumps(dataclasses.asdict(model.config)),
        "info": json.dumps(info or {}, sort_keys=True),
    }
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata=metadata)


def _fix(path: Path) -> str:
    return (
        f"{path}: pass a weights file written by `explog train` (see datasets/models/MODEL_CARD.md)"
    )


SHA256_SUFFIX = ".sha256"
"""A weights file may have its expected sha256 beside it (``NAME.safetensors.sha256``, the
shipped model has one); load_weights refuses bytes that do not match it."""

PINNED_SHA256: dict[str, str] = {
    SHIPPED_WEIGHTS: "3d65c4c0dbed4877e3f7afdee46bcebf331ae78481f730a6431843114f7b59bf",
}
"""The sha256 of each shipped weights file (by its path relative to the project root, as
configurations name it), the one datasets/models/MODEL_CARD.md records. Kept in the package,
where it cannot be deleted with a sidecar: a changed shipped file is refused."""

PINS = ("shipped", "sidecar", "unpinned")
"""What checked a loaded file's bytes: the package's :data:`PINNED_SHA256` (a shipped file),
the ``.sha256`` sidecar beside it, or nothing (a user's own file: it runs, and the run's
provenance says ``weights_pin: unpinned``)."""


def _check_recorded_sha256(path: Path, sha256: str) -> str:
    """Which record (:data:`PINS`) the bytes were checked against; InputError on a mismatch."""
    resolved = path.resolve()
    for relative, pinned in PINNED_SHA256.items():
        if shipped(relative).resolve() == resolved:
            if pinned != sha256:
                raise InputError(
                    f"shipped weights file {path} has sha256 {sha256[:12]}, the package pins "
                    f"{pinned[:12]}: the file was changed; restore it (git checkout {path}) "
                    "or pass --weights with another file"
                )
            return "shipped"
    sidecar = path.with_name(path.name + SHA256_SUFFIX)
    try:
        recorded = sidecar.read_text(encoding="ascii").split()[0].lower()
    except (OSError, UnicodeDecodeError, IndexError):
        return "unpinned"  # no sidecar: nothing recorded to check against
    if recorded != sha256:
        raise InputError(
            f"weights file {path} has sha256 {sha256[:12]}, {sidecar.name} beside it records "
            f"{recorded[:12]}: the file was changed; restore it (git checkout {path}) or pass "
            "--weights with another file"
        )
    return "sidecar"


def load_weights(path: str | Path, *, device: str = "cpu") -> LoadedWeights:
    """Build the model a weights file describes and load it; InputError on any problem."""
    from safetensors.torch import load as load_tensors

    path = Path(path)
    if not path.is_file():
        raise InputError(f"weights file not found: {_fix(path)}")
    try:
        # One read: the sha256 the log records is that of the bytes the model is built from.
        data = path.read_bytes()
        sha256 = hashlib.sha256(data).hexdigest()
        metadata = _safetensors_metadata(data)
        tensors = load_tensors(data)
    except Exception as exc:  # safetensors raises its own error types, or OSError
        raise InputError(
            f"weights file is truncated or not safetensors ({type(exc).__name__}): {_fix(path)}"
        ) from None
    pin = _check_recorded_sha256(path, sha256)
    if metadata.get("format") != WEIGHTS_FORMAT:
        raise InputError(f"weights file has no {WEIGHTS_FORMAT!r} metadata: {_fix(path)}")
    if metadata.get("format_version") != WEIGHTS_FORMAT_VERSION:
        raise InputError(
            f"weights format version {metadata.get('format_version')!r} is not "
            f"{WEIGHTS_FORMAT_VERSION!r}: {_fix(path)}"
        )
    try:
        config = ModelConfig(**json.loads(metadata["model_config"]))
        info = json.loads(metadata.get("info", "{}"))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"weights file has a bad model_config ({exc}): {_fix(path)}") from None
    model = UNet(config)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(tensors))
    extra = sorted(set(tensors) - set(expected))
    if missing or extra:
        name = (missing or extra)[0]
        kind = "lacks tensor" if missing else "has unexpected tensor"
        raise InputError(f"weights file {kind} {name!r} for its model_config: {_fix(path)}")
    for name, ref in expected.items():
        got = tensors[name]
        if tuple(got.shape) != tuple(ref.shape) or got.dtype != ref.dtype:
            raise InputError(
                f"weights tensor {name!r} is {got.dtype} {tuple(got.shape)}, expected "
                f"{ref.dtype} {tuple(ref.shape)}: {_fix(path)}"
            )
        if got.is_floating_point() and not bool(torch.isfinite(got).all()):
            raise InputError(f"weights tensor {name!r} has NaN or inf values: {_fix(path)}")
    model.load_state_dict(tensors)
    model.eval()
    return LoadedWeights(model=model.to(device), config=config, info=info, sha256=sha256, pin=pin)


def _safetensors_metadata(data: bytes) -> dict[str, str]:
    """The ``__metadata__`` of a safetensors file's JSON header (8-byte length, then JSON)."""
    (length,) = struct.unpack("<Q", data[:8])
    if length > len(data) - 8:
        raise ValueError("header longer than the file")
    header = json.loads(data[8 : 8 + length].decode("utf-8"))
    meta = header.get("__metadata__") or {}
    if not isinstance(meta, dict):
        raise ValueError("__metadata__ is not an object")
    return {str(k): str(v) for k, v in meta.items()}
