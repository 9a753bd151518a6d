"""mjflap's MuJoCo plugins for any MuJoCo client in this environment (``import mujoco`` hook).

MuJoCo's Python package calls every ``mujoco.plugins`` entry point when it is
imported (``mujoco/__init__.py``, ``_load_all_bundled_plugins``); mjflap
declares :func:`load` there (``pyproject.toml``), so after ``pip install``
the ``mjflap.wing`` and ``mjflap.kinematics`` plugins are registered in any
process that imports MuJoCo -- ``python -m mujoco.viewer --mjcf
models/scene.xml`` opens the flapping hawkmoth. It imports nothing of mjflap
(it runs inside ``import mujoco``); :func:`mjflap.sim.plugin.load_plugins`
is the checked loader mjflap itself uses (loading twice is harmless).
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["load"]


def load() -> None:
    """Register mjflap's engine plugins with MuJoCo, if the library was built.

    Without the library (no C compiler at install time) nothing happens here;
    mjflap's own loader names the fix when a model needs the plugins.
    """
    import mujoco

    name = "libmjflap_plugin.dylib" if sys.platform == "darwin" else "libmjflap_plugin.so"
    path = Path(__file__).resolve().parents[1] / "plugin" / name
    if path.is_file():
        mujoco.mj_loadPluginLibrary(str(path))
