"""An mjflap insect model with its engine plugins configured: coefficients, held body.

The ``mjflap.wing`` plugins (:mod:`mjflap.sim.plugin`) read their coefficient
set (l_f, l_t of eq 2.8/2.13 of Nakata, Liu & Bomphrey 2015) and planform
strips from the MJCF config, i.e. when the model is compiled.
:func:`coefficient_model` compiles a model file with the coefficients a
flight needs (and, for a held body, without the free joint and with the
still-air forms); :func:`check_coefficients` tells whether a compiled model
carries a given set (:class:`mjflap.sim.Simulation` refuses one that does not).
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np

from mjflap.core.coefficients import CoefficientSet
from mjflap.errors import InputError
from mjflap.sim import plugin
from mjflap.sim.model import (
    DEFAULT_MODEL_PATH,
    JOINT_KINDS,
    PIVOT_SITES,
    ROOT_JOINT,
    SIDES,
    WING_PLUGINS,
)

__all__ = ["check_coefficients", "coefficient_model", "configure_wings", "held_model",
           "model_xml", "with_timestep"]


def _held_spec(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """Remove the free root joint (the thorax becomes welded at its pose) and
    drop its entries from the keyframes."""
    root = spec.joint(ROOT_JOINT)
    if root is None:
        return spec
    spec.delete(root)
    for key in spec.keys:
        if len(key.qpos) >= 7:
            key.qpos = list(key.qpos)[7:]
        if len(key.qvel) >= 6:
            key.qvel = list(key.qvel)[6:]
    return spec


def _wing_settings(side: str, still: bool) -> dict:
    return {"pivot": PIVOT_SITES[side], "feathering": f"{JOINT_KINDS[2]}_{side}",
            "mirror": side == "left", "still": still}


def configure_wings(spec: mujoco.MjSpec, coeffs: CoefficientSet, *, still: bool) -> None:
    """Give the ``mjflap.wing`` instances of an insect's spec the coefficients ``coeffs``.

    Parameters
    ----------
    spec : mujoco.MjSpec
        An mjflap insect (wing instances :data:`mjflap.sim.model.WING_PLUGINS`).
    coeffs : CoefficientSet
        For the model's planform and air density.
    still : bool
        The lumped still-air forms while the wind is zero (a held body).

    Raises
    ------
    InputError
        If the spec lacks a wing instance.
    """
    for side in SIDES:
        p = spec.plugin(WING_PLUGINS[side])
        if p is None:
            raise InputError(f"model: no mjflap.wing instance {WING_PLUGINS[side]!r}")
        wind = p.config.get("wind", "") if hasattr(p.config, "get") else ""
        cfg = plugin.wing_config(coeffs, **_wing_settings(side, still))
        if wind:
            cfg["wind"] = wind
        p.config = cfg


def _config(model: mujoco.MjModel, instance: int) -> list[str]:
    """The config strings of a plugin instance, in the plugin's attribute order."""
    a = int(model.plugin_attradr[instance])
    b = int(model.plugin_attradr[instance + 1]) if instance + 1 < model.nplugin \
        else int(model.npluginattr)
    return bytes(model.plugin_attr[a:b]).decode().split("\0")


def check_coefficients(model: mujoco.MjModel, coeffs: CoefficientSet) -> None:
    """Raise unless the model's wing plugins carry ``coeffs`` (l_f, l_t and strips).

    Parameters
    ----------
    model : mujoco.MjModel
        An mjflap insect with ``mjflap.wing`` instances.
    coeffs : CoefficientSet
        The coefficients the simulation is meant to fly.

    Raises
    ------
    InputError
        Naming the set the model carries and how to build one with ``coeffs``.
    """
    order = ("coefficients", "force", "torque", "r", "chord", "dr")
    for side in SIDES:
        inst = plugin.wing_instances(model).get(WING_PLUGINS[side])
        if inst is None:
            raise InputError(f"model: no mjflap.wing instance {WING_PLUGINS[side]!r}")
        cfg = _config(model, inst)
        got = dict(zip(order, cfg[:len(order)], strict=True))
        want = plugin.wing_config(coeffs, **_wing_settings(side, False))
        same = all(np.array_equal(np.array(got[k].split(), float),
                                  np.array(want[k].split(), float)) for k in order[1:])
        same = same and (cfg[10] or "0") == want["exact_rotation"]  # 11th wing attribute
        if not same:
            raise InputError(
                f"Simulation: the model's mjflap.wing {WING_PLUGINS[side]!r} carries the "
                f"coefficient set {got['coefficients']!r}, not {coeffs.name!r}; build the model "
                "with them (mjflap.sim.simulation.coefficient_model(path, coeffs), "
                "load_simulation(aero=...) or build_spec(morph, coeffs=...))")


def coefficient_model(model_path: str | Path | None = None,
                      coeffs: CoefficientSet | None = None, *,
                      fixed_body: bool = False) -> mujoco.MjModel:
    """An mjflap model file compiled with its wing plugins carrying ``coeffs``.

    Parameters
    ----------
    model_path : str or Path, optional
        An mjflap model file (default the packaged hawkmoth; held, it is built
        from its morphology, :func:`mjflap.sim.model.build_spec`, as the
        file was).
    coeffs : CoefficientSet, optional
        Coefficients of both wings (default: the file's own).
    fixed_body : bool
        Hold the body still (the free root joint removed, keyframes trimmed,
        the wings' still-air forms on).

    Returns
    -------
    mujoco.MjModel
        The compiled model.

    Raises
    ------
    InputError
        If the file is missing or MuJoCo cannot load it.
    """
    plugin.load_plugins()
    try:
        if model_path is None and fixed_body:  # built exactly, as the file is generated
            from mjflap.sim.model import build_spec
            from mjflap.sim.morphology import hawkmoth_morphology

            spec = build_spec(hawkmoth_morphology(), free=False)
        else:
            path = Path(DEFAULT_MODEL_PATH if model_path is None else model_path)
            if not path.is_file():
                raise InputError(f"load_simulation: no model file at {str(path)!r}")
            spec = mujoco.MjSpec.from_file(str(path))
            if fixed_body:
                _held_spec(spec)
        if coeffs is not None:
            configure_wings(spec, coeffs, still=fixed_body)
        elif fixed_body:
            for side in SIDES:
                p = spec.plugin(WING_PLUGINS[side])
                if p is not None:
                    p.config = {**dict(p.config), "still": "1"}
        model = spec.compile()
        _remember(model, spec.to_xml())
        return model
    except ValueError as exc:
        raise InputError(f"load_simulation: MuJoCo could not load "
                         f"{str(model_path or DEFAULT_MODEL_PATH)!r}: {exc}") from exc


#: the MJCF text of recently compiled or derived models (kept with the model, so
#: that an id is never reused while it is here), for flight logs' model.xml:
#: MuJoCo's mj_saveLastXML knows only the last model parsed from XML
_XML: list[tuple[mujoco.MjModel, str]] = []


def _remember(model: mujoco.MjModel, xml: str) -> None:
    _XML.append((model, xml))
    del _XML[:-64]


def model_xml(model: mujoco.MjModel) -> str:
    """The MJCF text of a model made by :func:`coefficient_model` or :func:`with_timestep`.

    Parameters
    ----------
    model : mujoco.MjModel
        The model (compared by identity).

    Returns
    -------
    str
        Its XML (exact plugin configs, MuJoCo's number format elsewhere; the
        kinematics numeric as the model holds it now, at full precision: it is
        written at run time, :func:`mjflap.sim.plugin.set_kinematics`), ""
        for a model made otherwise.
    """
    xml = next((x for m, x in reversed(_XML) if m is model), "")
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, plugin.KINEMATICS_NUMERIC)
    if not xml or nid < 0:
        return xml
    a, n = int(model.numeric_adr[nid]), int(model.numeric_size[nid])
    data = " ".join(repr(float(v)) for v in model.numeric_data[a:a + n])
    pattern = re.compile(rf'(<numeric name="{plugin.KINEMATICS_NUMERIC}"[^>]*?) data="[^"]*"')
    return pattern.sub(lambda mt: f'{mt.group(1)} data="{data}"', xml, count=1)


def with_timestep(model: mujoco.MjModel, timestep: float) -> mujoco.MjModel:
    """A copy of ``model`` with another timestep (its XML follows, :func:`model_xml`).

    Parameters
    ----------
    model : mujoco.MjModel
        The model.
    timestep : float
        The copy's ``opt.timestep`` [s].

    Returns
    -------
    mujoco.MjModel
        The copy.
    """
    import copy

    out = copy.copy(model)
    out.opt.timestep = float(timestep)
    xml = model_xml(model)
    if xml:
        spec = mujoco.MjSpec.from_string(xml)
        spec.option.timestep = float(timestep)
        _remember(out, spec.to_xml())
    return out


def held_model(model_path: str | Path | None = None) -> mujoco.MjModel:
    """The insect model with its body held still (welded to the world at the thorax pose).

    Parameters
    ----------
    model_path : str or Path, optional
        An mjflap model file; default the packaged hawkmoth.

    Returns
    -------
    mujoco.MjModel
        The model without its free root joint (keyframes trimmed to match), its
        wings on the still-air forms.

    Raises
    ------
    InputError
        If the file is missing or MuJoCo cannot load it.
    """
    return coefficient_model(model_path, fixed_body=True)
