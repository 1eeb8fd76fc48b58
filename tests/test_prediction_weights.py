"""safetensors weights: round trip, and one InputError line for every bad file."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from explorer.errors import InputError
from explorer.prediction.infer import Predictor
from explorer.prediction.weights import load_weights, save_weights
from tests.prediction_helpers import random_map, tiny_model


def test_round_trip_gives_the_same_predictions(tmp_path: Path) -> None:
    model = tiny_model(96)
    path = tmp_path / "w.safetensors"
    save_weights(path, model, info={"config_name": "tiny"})
    loaded = load_weights(path)
    assert loaded.config == model.config and loaded.info == {"config_name": "tiny"}
    assert not (tmp_path / "w.safetensors.partial").exists()
    log_odds, observed = random_map()
    c = np.array([[50.0, 60.0]])
    a = Predictor(model).predict(log_odds, observed, c, seed=1, step=2)
    b = Predictor.load(path).predict(log_odds, observed, c, seed=1, step=2)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.variance, b.variance)


def _expect_one_line(path: Path, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        Predictor.load(path)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    _expect_one_line(tmp_path / "nope.safetensors", "not found")


def test_garbage_and_truncated_files(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"\x00\x01 this is not safetensors" * 10)
    _expect_one_line(garbage, "truncated or not safetensors")
    good = tmp_path / "good.safetensors"
    save_weights(good, tiny_model(96))
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    _expect_one_line(truncated, "truncated or not safetensors")


def test_foreign_safetensors_without_metadata(tmp_path: Path) -> None:
    path = tmp_path / "foreign.safetensors"
    save_file({"x": torch.zeros(3)}, str(path))
    _expect_one_line(path, "metadata")


def _rewrite(src: Path, dst: Path, tensors_fn=None, config_fn=None) -> None:  # type: ignore[no-untyped-def]
    from safetensors import safe_open

    with safe_open(str(src), framework="pt") as f:
        meta = dict(f.metadata())
        tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    if tensors_fn:
        tensors = tensors_fn(tensors)
    if config_fn:
        meta["model_config"] = json.dumps(config_fn(json.loads(meta["model_config"])))
    save_file(tensors, str(dst), metadata=meta)


def test_mismatched_shapes_names_and_config(tmp_path: Path) -> None:
    good = tmp_path / "good.safetensors"
    model = tiny_model(96)
    save_weights(good, model)
    name = "encoder.stem.0.weight"

    bad_shape = tmp_path / "shape.safetensors"
    _rewrite(good, bad_shape, tensors_fn=lambda t: {**t, name: torch.zeros(4, 3, 7, 7)})
    _expect_one_line(bad_shape, "encoder.stem.0.weight")

    missing = tmp_path / "missing.safetensors"
    _rewrite(good, missing, tensors_fn=lambda t: {k: v for k, v in t.items() if k != name})
    _expect_one_line(missing, "lacks tensor")

    wider = tmp_path / "config.safetensors"
    cfg = dataclasses.asdict(model.config)
    _rewrite(good, wider, config_fn=lambda c: {**c, "encoder_widths": [8, 8, 8, 16]})
    _expect_one_line(wider, "expected")
    assert cfg["encoder_widths"] == (4, 8, 8, 16)

    bad_config = tmp_path / "badcfg.safetensors"
    _rewrite(good, bad_config, config_fn=lambda c: {**c, "input_size": 100})
    _expect_one_line(bad_config, "model_config")

    nan = tmp_path / "nan.safetensors"
    _rewrite(good, nan, tensors_fn=lambda t: {**t, name: torch.full_like(t[name], float("nan"))})
    _expect_one_line(nan, "NaN")


def test_cli_bad_weights_file_is_one_line_and_exit_code_2(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from explog.cli import app

    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"garbage")
    result = CliRunner().invoke(app, ["evaluate-model", "--weights", str(bad)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "truncated or not safetensors" in lines[0]


def test_a_changed_shipped_file_is_refused_without_its_sidecar(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import explorer.paths
    from explorer.paths import SHIPPED_WEIGHTS

    # A checkout whose shipped weights were replaced and whose sidecar was deleted.
    shipped_copy = tmp_path / SHIPPED_WEIGHTS
    shipped_copy.parent.mkdir(parents=True)
    save_weights(shipped_copy, tiny_model(96))
    monkeypatch.setattr(explorer.paths, "PROJECT_ROOT", tmp_path)
    _expect_one_line(shipped_copy, "the package pins 3d65c4c0dbed")
    # The same bytes elsewhere are a user's own file: they load, unpinned.
    own = tmp_path / "own.safetensors"
    own.write_bytes(shipped_copy.read_bytes())
    assert load_weights(own).pin == "unpinned"


def test_provenance_says_how_the_weights_were_pinned(tmp_path: Path) -> None:
    from explog.service import build_config, prepare_run

    env = Path(__file__).parent / "data" / "two_rooms.json"
    own = tmp_path / "own.safetensors"
    save_weights(own, tiny_model(96))
    assert prepare_run(build_config(env, "PI_m")).provenance["weights_pin"] == "shipped"
    unpinned = prepare_run(build_config(env, "PI_m", weights=own)).provenance
    assert unpinned["weights_pin"] == "unpinned" and len(unpinned["weights_sha256"]) == 64
    own.with_name(own.name + ".sha256").write_text(unpinned["weights_sha256"] + "  own\n")
    assert prepare_run(build_config(env, "PI_m", weights=own)).predictor.weights_pin == "sidecar"
    assert "weights_pin" not in prepare_run(build_config(env, "I_m")).provenance
