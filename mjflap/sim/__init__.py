"""The MuJoCo layer: a flapping insect in MuJoCo with quasi-steady wing loads.

Modules in data-path order (Nakata, Liu & Bomphrey 2015 for the equations):

* :mod:`mjflap.sim.morphology` -- what the insect is, MuJoCo-free:
  :class:`Morphology` (masses, body size, planform, pivots, stroke plane), the
  hawkmoth and bumblebee presets, mass properties, and the
  :class:`BodyGeometry` the averaged trim balances;
* :mod:`mjflap.sim.model` -- the insect as an MJCF model, built from a
  :class:`Morphology` (body, stroke-plane and wing bodies; wing body frame =
  the eq 2.1 wing frame, joint angles = phi, theta, alpha); the committed
  ``hawkmoth.xml`` is its output; :func:`geometry_from_model` reads a model
  back into a :class:`BodyGeometry`;
* :mod:`mjflap.sim.actuation` -- servos that make the hinges track prescribed
  eq 2.1 kinematics (position + velocity servo + inverse-dynamics
  feedforward), the Fourier series evaluated by one compiled function;
* :mod:`mjflap.sim.kernel` -- the compiled per-step kernel (actuation,
  eq 2.6-2.14 loads of both wings, injection, recording) and its data layout;
* :mod:`mjflap.sim.injection` -- :class:`AeroInjector`: the kernel fed from
  the MuJoCo state (rotation, velocities, lagged accelerations of the
  added-mass terms, mirror-image left wing), the wrench written into
  ``data.xfrc_applied``; :func:`reference_loads`, its numpy reference;
* :mod:`mjflap.sim.simulation` -- :class:`Simulation`: ``mj_step1`` -> kernel
  -> ``mj_step2`` per step, or whole chunks of steps in compiled code; state
  (:meth:`Simulation.set_state`), observers, divergence checks;
  :func:`load_simulation`, the front door;
* :mod:`mjflap.sim.trajectory` -- what a run records (:class:`Trajectory`,
  :class:`StepRecord`);
* :mod:`mjflap.sim.libmujoco` -- the loaded libmujoco reached from compiled code.

The aerodynamics itself is :mod:`mjflap.core` (MuJoCo-free); this layer only
feeds it MuJoCo's state and applies its loads.
"""

from mjflap._lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    # morphology (MuJoCo-free: what the insect is)
    "Morphology": "mjflap.sim.morphology",
    "hawkmoth_morphology": "mjflap.sim.morphology",
    "bumblebee_morphology": "mjflap.sim.morphology",
    "BodyGeometry": "mjflap.sim.morphology",
    "body_geometry": "mjflap.sim.morphology",
    # model (the insect as MJCF)
    "geometry_from_model": "mjflap.sim.model",
    "DEFAULT_MODEL_PATH": "mjflap.sim.model",
    "air_properties": "mjflap.sim.model",
    "build_spec": "mjflap.sim.model",
    "build_xml": "mjflap.sim.model",
    "check_model": "mjflap.sim.model",
    "load_model": "mjflap.sim.model",
    # actuation
    "Actuation": "mjflap.sim.actuation",
    # engine plugins (mjflap/plugin) and attaching wings to any model
    "plugin_library": "mjflap.sim.plugin",
    "load_plugins": "mjflap.sim.plugin",
    "set_kinematics": "mjflap.sim.plugin",
    "set_wind": "mjflap.sim.plugin",
    "wing_sensors": "mjflap.sim.plugin",
    "attach": "mjflap.sim.attach",
    "WingMount": "mjflap.sim.attach",
    # injection
    "AeroInjector": "mjflap.sim.injection",
    "STRIPS": "mjflap.sim.injection",
    "reference_loads": "mjflap.sim.injection",
    # simulation
    "Simulation": "mjflap.sim.simulation",
    "held_model": "mjflap.sim.simulation",
    "load_simulation": "mjflap.sim.simulation",
    # trajectory
    "StepRecord": "mjflap.sim.trajectory",
    "Trajectory": "mjflap.sim.trajectory",
    "load_trajectory": "mjflap.sim.trajectory",
})
