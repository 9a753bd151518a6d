"""Foxglove messages of a flight log: JSON schemas, scene entities, frame transforms.

The log's JSON channels use the published Foxglove message types, so Foxglove
shows the flight in 3D without an extension:

* ``/tf`` (``foxglove.FrameTransforms``): world -> thorax -> wing_right /
  wing_left, the thorax pose in the world frame and each wing's pose relative
  to the thorax ([m], quaternions x y z w);
* ``/scene/forces`` (``foxglove.SceneUpdate``): one arrow per wing from its
  centre of mass along its aerodynamic force (world frame), ``force_scale``
  [m/N] long;
* ``/scene/model`` (``foxglove.SceneUpdate``): the body and wing geoms as
  primitives in the moving frames (:func:`model_scene_entities`), once per chunk.

The per-frame messages are written by the compiled encoder
(:mod:`mjflap.logs.encoder`) from the fixed-width templates built here
(:func:`frame_transforms_template`, :func:`force_arrows_template`,
:func:`scene_model_template`); the JSON Schemas are
:data:`FRAME_TRANSFORMS_SCHEMA` and :data:`SCENE_UPDATE_SCHEMA`.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np

from mjflap.logs.encoder import FLOAT_SLOT as F
from mjflap.logs.encoder import INT_SLOT as I
from mjflap.sim.model import SIDES, THORAX, WING_BODIES

__all__ = ["FRAME_TRANSFORMS_SCHEMA", "SCENE_UPDATE_SCHEMA", "WING_COLOR",
           "force_arrows_template", "frame_transforms_template", "model_scene_entities",
           "quaternion_x_to", "scene_model_template"]

# --------------------------------------------------------------------------
# JSON Schemas of the published foxglove.* message types
# --------------------------------------------------------------------------


def _obj(title: str, props: dict, description: str = "") -> dict:
    return {"title": title, "description": description, "type": "object", "properties": props}


_NUM = {"type": "number"}
_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_DURATION = {"type": "object", "title": "duration", "properties": {
    "sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0,
                                         "maximum": 999999999}}}
_VEC3 = _obj("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM}, "A vector in 3D space")
_POINT3 = _obj("foxglove.Point3", {"x": _NUM, "y": _NUM, "z": _NUM}, "A point in 3D space")
_QUAT = _obj("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM},
             "A quaternion (x, y, z, w)")
_POSE = _obj("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT},
             "A position and orientation in 3D space")
_COLOR = _obj("foxglove.Color", {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM},
              "A color in RGBA format, components in [0, 1]")


def _arr(item: dict) -> dict:
    return {"type": "array", "items": item}


_FRAME_TRANSFORM = _obj("foxglove.FrameTransform", {
    "timestamp": _TIME, "parent_frame_id": {"type": "string"},
    "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT},
    "A transform between two reference frames in 3D space")
FRAME_TRANSFORMS_SCHEMA = _obj("foxglove.FrameTransforms",
                               {"transforms": _arr(_FRAME_TRANSFORM)},
                               "An array of FrameTransform messages")
_ARROW = _obj("foxglove.ArrowPrimitive", {
    "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM,
    "head_diameter": _NUM, "color": _COLOR}, "A primitive representing an arrow")
_CUBE = _obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR},
             "A primitive representing a cube or rectangular prism")
_SPHERE = _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR},
               "A primitive representing a sphere or ellipsoid")
_CYLINDER = _obj("foxglove.CylinderPrimitive", {
    "pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM, "color": _COLOR},
    "A primitive representing a cylinder, elliptic cylinder, or truncated cone")
_TRIANGLES = _obj("foxglove.TriangleListPrimitive", {
    "pose": _POSE, "points": _arr(_POINT3), "color": _COLOR, "colors": _arr(_COLOR),
    "indices": _arr({"type": "integer", "minimum": 0})},
    "A primitive representing a set of triangles or a surface tiled by triangles")
_KEYVALUE = _obj("foxglove.KeyValuePair", {"key": {"type": "string"},
                                           "value": {"type": "string"}},
                 "A key with its associated value")
_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
    "lifetime": _DURATION, "frame_locked": {"type": "boolean"},
    "metadata": _arr(_KEYVALUE), "arrows": _arr(_ARROW), "cubes": _arr(_CUBE),
    "spheres": _arr(_SPHERE), "cylinders": _arr(_CYLINDER), "lines": _arr({"type": "object"}),
    "triangles": _arr(_TRIANGLES), "texts": _arr({"type": "object"}),
    "models": _arr({"type": "object"})},
    "A visual element in a 3D scene. An entity may be composed of multiple primitives which "
    "all share the same frame of reference.")
_DELETION = _obj("foxglove.SceneEntityDeletion", {
    "timestamp": _TIME, "type": {"title": "foxglove.SceneEntityDeletionType", "oneOf": [
        {"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
    "id": {"type": "string"}}, "Command to remove previously published entities")
SCENE_UPDATE_SCHEMA = _obj("foxglove.SceneUpdate", {"deletions": _arr(_DELETION),
                                                    "entities": _arr(_ENTITY)},
                           "An update to the entities displayed in a 3D scene")


def _stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _pose(p, q_wxyz) -> dict:
    return {"position": {"x": p[0], "y": p[1], "z": p[2]},
            "orientation": {"x": q_wxyz[1], "y": q_wxyz[2], "z": q_wxyz[3], "w": q_wxyz[0]}}


#: Colour of each wing's force arrow (RGBA, components in [0, 1])
WING_COLOR = {"right": {"r": 0.9, "g": 0.3, "b": 0.2, "a": 1.0},
               "left": {"r": 0.2, "g": 0.5, "b": 0.9, "a": 1.0}}


def quaternion_x_to(v: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion rotating +x onto the direction of ``v`` (the force arrows' orientation).

    The compiled encoder computes the same per arrow (``/scene/forces``); this
    is its plain reference, as tested.

    Parameters
    ----------
    v : ndarray, shape (3,)
        A direction, e.g. a wing's aerodynamic force [N], world frame.

    Returns
    -------
    tuple of float
        Unit quaternion (w, x, y, z): the shortest rotation of +x onto ``v``
        (identity for ``v = 0``, 180 degrees about z for ``v`` along -x).
    """
    n = float(np.linalg.norm(v))
    if n == 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    u = v / n
    w = 1.0 + u[0]
    if w < 1e-12:  # opposite to +x
        return (0.0, 0.0, 0.0, 1.0)
    q = np.array([w, 0.0, -u[2], u[1]])
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in q)


def model_scene_entities(model: mujoco.MjModel, t_ns: int) -> list[dict]:
    """The model's bodies as Foxglove scene entities (``foxglove.SceneEntity``).

    One entity per body with visible geoms (geom group < 3; thorax, wings),
    in the body's frame (``frame_locked``, so they move with ``/tf``):
    ellipsoids and spheres as spheres, boxes as cubes, cylinders and capsules
    as cylinders, meshes as triangle lists.

    Parameters
    ----------
    model : mujoco.MjModel
        The model; geom poses [m] in their body frames.
    t_ns : int
        Entity timestamp [ns].

    Returns
    -------
    list of dict
        JSON-ready ``foxglove.SceneEntity`` objects.
    """
    entities = []
    data_rgba = model.geom_rgba
    for b in range(1, model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        ent = {"timestamp": _stamp(t_ns), "frame_id": name, "id": f"body/{name}",
               "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": [],
               "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
               "triangles": [], "texts": [], "models": []}
        for g in np.flatnonzero(model.geom_bodyid == b):
            if model.geom_group[g] >= 3:  # collision / hidden geoms
                continue
            typ = mujoco.mjtGeom(int(model.geom_type[g]))
            size = model.geom_size[g]
            mat = model.geom_matid[g]
            rgba = model.mat_rgba[mat] if mat >= 0 else data_rgba[g]
            color = {"r": float(rgba[0]), "g": float(rgba[1]), "b": float(rgba[2]),
                     "a": float(max(rgba[3], 0.3))}
            pose = _pose(model.geom_pos[g].tolist(), model.geom_quat[g].tolist())
            T = mujoco.mjtGeom
            if typ in (T.mjGEOM_ELLIPSOID, T.mjGEOM_SPHERE):
                s = size if typ == T.mjGEOM_ELLIPSOID else np.repeat(size[0], 3)
                ent["spheres"].append({"pose": pose, "size": dict(zip("xyz", (2 * s).tolist(),
                                                                      strict=True)),
                                       "color": color})
            elif typ == T.mjGEOM_BOX:
                ent["cubes"].append({"pose": pose, "size": dict(zip("xyz", (2 * size).tolist(),
                                                                    strict=True)),
                                     "color": color})
            elif typ in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE):
                ent["cylinders"].append({"pose": pose, "size": {
                    "x": 2 * float(size[0]), "y": 2 * float(size[0]), "z": 2 * float(size[1])},
                    "bottom_scale": 1.0, "top_scale": 1.0, "color": color})
            elif typ == T.mjGEOM_MESH:
                m = model.geom_dataid[g]
                v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
                f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
                # MuJoCo stores mesh vertices in the mesh frame (centred and
                # aligned); geom_pos/quat place that frame in the body
                verts = model.mesh_vert[v0:v0 + nv]
                faces = model.mesh_face[f0:f0 + nf].ravel()
                ent["triangles"].append({
                    "pose": pose,
                    "points": [{"x": x, "y": y, "z": z} for x, y, z in verts.tolist()],
                    "color": color, "colors": [], "indices": faces.tolist()})
        if any(ent[k] for k in ("spheres", "cubes", "cylinders", "triangles")):
            entities.append(ent)
    return entities


# --------------------------------------------------------------------------
# Templates of the compiled encoder (F: a float, I: an integer placeholder)
# --------------------------------------------------------------------------


def frame_transforms_template() -> str:
    """The ``/tf`` message template: thorax in the world, wings in the thorax frame.

    Returns
    -------
    str
        ``foxglove.FrameTransforms`` JSON with placeholders, per transform:
        stamp (sec, nsec), translation (x y z) [m], rotation (x y z w).
    """
    stamp = '{"timestamp":{"sec":' + I + ',"nsec":' + I + '},'
    pose = ('"translation":{"x":' + F + ',"y":' + F + ',"z":' + F + '},"rotation":{"x":' + F
            + ',"y":' + F + ',"z":' + F + ',"w":' + F + '}}')
    return ('{"transforms":[' + ",".join(
        stamp + f'"parent_frame_id":"{parent}","child_frame_id":"{child}",' + pose
        for parent, child in [("world", THORAX)] + [(THORAX, WING_BODIES[s]) for s in SIDES])
        + "]}")


def force_arrows_template(force_scale: float) -> str:
    """The ``/scene/forces`` message template: one arrow per wing.

    Parameters
    ----------
    force_scale : float
        Arrow length per newton [m/N] (recorded in the entity's metadata).

    Returns
    -------
    str
        ``foxglove.SceneUpdate`` JSON with placeholders: stamp (sec, nsec), then
        per wing (right, left) the arrow pose (position [m], orientation
        x y z w, world frame), shaft length and head length [m].
    """
    arrows = []
    for s in SIDES:
        c = WING_COLOR[s]
        arrows.append(
            '{"pose":{"position":{"x":' + F + ',"y":' + F + ',"z":' + F + '},'
            '"orientation":{"x":' + F + ',"y":' + F + ',"z":' + F + ',"w":' + F + '}},'
            '"shaft_length":' + F + ',"shaft_diameter":0.0015,"head_length":' + F + ','
            f'"head_diameter":0.003,"color":{{"r":{c["r"]},"g":{c["g"]},"b":{c["b"]},'
            f'"a":{c["a"]}}}}}')
    return ('{"deletions":[],"entities":[{"timestamp":{"sec":' + I + ',"nsec":' + I + '},'
            '"frame_id":"world","id":"aero_forces","lifetime":{"sec":0,"nsec":0},'
            '"frame_locked":false,"metadata":[{"key":"scale_m_per_N","value":"'
            + repr(force_scale) + '"}],"arrows":[' + ",".join(arrows)
            + '],"cubes":[],"spheres":[],"cylinders":[],"lines":[],"triangles":[],'
            '"texts":[],"models":[]}]}')


#: A timestamp [ns] whose digits cannot occur in the model's entities
_MARK_NS = 1234567890 * 1_000_000_000 + 987654321


def scene_model_template(model: mujoco.MjModel) -> str:
    """The ``/scene/model`` message template: :func:`model_scene_entities`.

    Parameters
    ----------
    model : mujoco.MjModel
        The logged model.

    Returns
    -------
    str
        ``foxglove.SceneUpdate`` JSON (compact) with two integer placeholders,
        stamp sec and nsec, per entity.

    Raises
    ------
    RuntimeError
        The marker timestamp also occurs inside the entities.
    """
    ents = model_scene_entities(model, _MARK_NS)
    text = json.dumps({"deletions": [], "entities": ents}, separators=(",", ":"))
    n = len(ents)
    text = text.replace('"sec":1234567890', '"sec":' + I).replace('"nsec":987654321',
                                                                   '"nsec":' + I)
    if text.count(I) != 2 * n:  # pragma: no cover - a marker inside the data
        raise RuntimeError("flight log: scene model template")
    return text
