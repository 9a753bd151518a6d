"""The README's Python examples run as written (in a scratch directory) and
print what the README's tables say."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_readme_has_python_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(index, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-c", BLOCKS[index]], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-4000:]
    if "FlightLog" in BLOCKS[index]:
        assert "replay identical: True" in out.stdout
        assert (tmp_path / "flight.mcap").stat().st_size > 0
    if "fly_hover" in BLOCKS[index]:
        # the closed-loop section: the 0.5 m/s side gust is survived
        assert out.stdout.strip().splitlines()[-1] == "True"
    if "validate" in BLOCKS[index]:
        # the README's validation table: housefly 129.76 -> 120.00
        assert "ciqsm: vertical force error -0.67%, power error +1.18%, force PCC 0.967" \
            in out.stdout
        assert "bem: vertical force error +27.23%" in out.stdout
