"""Scripts can't rot: every script in scripts/ answers --help and runs --quick.

The README's speed and accuracy figures come from these scripts, so each one
runs here on its real code path at a tiny size (``--quick``), in a fresh
interpreter, from a scratch working directory: it must exit 0 and must write
nothing into the repository. Benchmarks that print ``--json`` must print one
JSON object. Timings themselves are never asserted (that is the benchmarks'
job, as ratios against a baseline of the same run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "scripts").glob("*.py"))


def _tracked_state() -> str:
    out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all", "--",
                          "mjflap", "models", "scripts", "tests"], cwd=ROOT, capture_output=True,
                         text=True, check=False)
    return out.stdout if out.returncode == 0 else ""


def _run(script: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, str(script), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_every_script_is_covered():
    assert len(SCRIPTS) >= 6


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_help(script, tmp_path):
    out = _run(script, "--help", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "--quick" in out.stdout


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_quick(script, tmp_path):
    before = _tracked_state()
    help_text = _run(script, "--help", cwd=tmp_path).stdout
    args = ["--quick"] + (["--json"] if "--json" in help_text else [])
    out = _run(script, *args, cwd=tmp_path)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    if "--json" in args:
        lines = [ln for ln in out.stdout.strip().splitlines() if ln.strip()]
        start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("{"))
        assert isinstance(json.loads("\n".join(lines[start:])), dict)
    assert _tracked_state() == before, f"{script.name} --quick wrote into the repository"
