"""Public functions and classes have numpydoc docstrings that parse.

For every name in the curated ``__all__`` of mjflap and of its layer
subpackages (and the public methods those classes define), numpydoc's own
validator must not report: a missing docstring (GL08), an unknown section
(GL06), an undocumented or unknown parameter (PR01, PR02), or a missing
Returns section where the function returns something (RT01). Frames, units and
the paper's equation numbers go in those sections' text.
"""

from __future__ import annotations

import importlib
import inspect

import numpydoc.validate
import pytest

PACKAGES = ("mjflap", "mjflap.core", "mjflap.cases", "mjflap.sim", "mjflap.flight",
            "mjflap.logs")
CHECKS = {"GL08", "GL06", "PR01", "PR02", "RT01"}


def _targets() -> list[str]:
    seen: set[str] = set()
    out: list[str] = []
    for package in PACKAGES:
        mod = importlib.import_module(package)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            path = f"{obj.__module__}.{obj.__qualname__}"
            if path in seen:
                continue
            seen.add(path)
            out.append(path)
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if attr.startswith("_") or not inspect.isfunction(member):
                        continue
                    out.append(f"{path}.{attr}")
    return out


TARGETS = _targets()


def test_there_is_a_public_api():
    assert len(TARGETS) > 40


@pytest.mark.parametrize("target", TARGETS)
def test_numpydoc(target):
    errors = [f"{code}: {msg}" for code, msg in numpydoc.validate.validate(target)["errors"]
              if code in CHECKS]
    assert errors == [], target
