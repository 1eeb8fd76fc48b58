"""The network's oneDNN instruction-set cap (docs/method.md section 9.2): set before the
first model exists, unless the environment sets it. The stored fixture logs
(tests/test_regression_plugin.py) show that it matters: written on AVX2 machines, they
reproduce bit for bit on an AVX-512 one only with it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

SNIPPET = (
    "import os, torch; from explorer.prediction.model import UNet; "
    "print(os.environ.get('ONEDNN_MAX_CPU_ISA'))"
)


@pytest.mark.parametrize(("given", "expected"), [(None, "AVX2"), ("DEFAULT", "DEFAULT")])
def test_the_cap_is_set_unless_the_environment_sets_it(given: str | None, expected: str) -> None:
    env = {k: v for k, v in os.environ.items() if k != "ONEDNN_MAX_CPU_ISA"}
    if given is not None:
        env["ONEDNN_MAX_CPU_ISA"] = given
    out = subprocess.run(
        [sys.executable, "-c", SNIPPET], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == expected
