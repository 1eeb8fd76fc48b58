"""Where the project's shipped data lives, independent of the current folder.

Shipped data (evaluation floor plans, model weights and card, reference logs) sits under
``datasets/`` at the root of the source tree that holds the packages (the editable install's
checkout). Paths to it are written relative (``datasets/models/unet_cpu.safetensors``) in
configurations and logs, so that a log names the same file on every machine; they are resolved
here, at the point of use.
"""

from __future__ import annotations

from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
"""The source tree that holds the packages (and ``datasets/``)."""

SHIPPED_WEIGHTS = "datasets/models/unet_cpu.safetensors"
"""The shipped map-prediction weights, relative to :data:`PROJECT_ROOT`."""

ENVIRONMENTS = "datasets/environments"
"""The shipped evaluation floor plans env1..env4, relative to :data:`PROJECT_ROOT`."""


def shipped(relative: str | Path) -> Path:
    """Absolute path of a shipped file named relative to the project root."""
    return PROJECT_ROOT / relative


def resolve_data_path(path: str | Path) -> Path:
    """The file a configured path names.

    Absolute paths, and relative paths that exist from the current folder, are the user's
    files. A relative path that does not exist there is looked up under the project root
    (the shipped ``datasets/...`` files); if it is not there either, the path is returned as
    given, so that the error names what the user wrote.
    """
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p
    candidate = PROJECT_ROOT / p
    return candidate if candidate.exists() else p
