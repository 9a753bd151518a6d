"""The libmujoco that the ``mujoco`` bindings loaded, reached from compiled code.

mjflap's compiled stepping loop (:mod:`mjflap.sim.kernel`) and the flight
log's pose kinematics (:mod:`mjflap.logs`) call MuJoCo's C functions
(``mj_step1``, ``mj_step2``, ``mj_kinematics``) directly from numba. This module
finds the already-loaded library, gives C function addresses, and holds the one
intrinsic that calls them. Every function returns a reason string instead of an
address where the library cannot be reached, so callers can say why they fall
back to the bindings.
"""

from __future__ import annotations

import ctypes

import llvmlite.ir as ir
import mujoco
import numpy as np
from numba import types
from numba.extending import intrinsic

__all__ = ["CALLBACKS", "call_void_pp", "mujoco_function_address", "mujoco_library",
           "step_functions"]


@intrinsic
def call_void_pp(typingctx, fn, a, b):  # pragma: no cover - compiled
    """Call the C function at address ``fn`` as ``void fn(void*, void*)`` (compiled code only).

    Used as ``call_void_pp(fn, a, b)`` inside numba functions, e.g. MuJoCo's
    ``mj_step1(const mjModel*, mjData*)``. An intrinsic instead of a ctypes
    object so that no address is baked into the compiled code, which keeps the
    on-disk cache valid across processes.

    Parameters
    ----------
    typingctx : numba.core.typing.Context
        Supplied by numba, not by the caller.
    fn : int
        Address of the C function (:func:`mujoco_function_address`).
    a, b : int
        Its two pointer arguments (e.g. ``model._address``, ``data._address``).

    Returns
    -------
    tuple
        numba's (signature, codegen) pair; the call itself returns nothing.
    """
    sig = types.void(types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        f, pa, pb = args
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
        builder.call(builder.inttoptr(f, fnty.as_pointer()),
                     [builder.inttoptr(pa, vp), builder.inttoptr(pb, vp)])
        return context.get_dummy_value()

    return sig, codegen


#: MuJoCo's global callbacks; any installed one selects the bindings' path
CALLBACKS = ("mjcb_control", "mjcb_passive", "mjcb_act_bias", "mjcb_act_dyn", "mjcb_act_gain",
              "mjcb_contactfilter", "mjcb_sensor", "mjcb_time")
_API: np.ndarray | str | None = None
_LIB: ctypes.CDLL | str | None = None


def mujoco_library() -> ctypes.CDLL | str:
    """The libmujoco that the ``mujoco`` bindings have loaded, as a ctypes library.

    The library is looked up among the process's loaded objects (Linux:
    /proc/self/maps; else next to the package) and opened with RTLD_NOLOAD, so
    it is the already-loaded instance (dlopen of a loaded path returns its
    handle; a second copy would have its own globals); the version it reports
    must equal the bindings'. Looked up once per process.

    Returns
    -------
    ctypes.CDLL or str
        The library, or why it is unavailable.
    """
    global _LIB
    if _LIB is not None:
        return _LIB
    import glob
    import os

    try:
        pkg = os.path.dirname(mujoco.__file__)
        paths = []
        try:
            with open("/proc/self/maps") as f:
                paths = sorted({ln.split(None, 5)[5].strip() for ln in f
                                if "libmujoco" in ln and len(ln.split(None, 5)) == 6})
        except OSError:
            pass
        paths = paths or sorted(glob.glob(os.path.join(pkg, "libmujoco*"))
                                + glob.glob(os.path.join(pkg, "mujoco*.dll")))
        if not paths:
            _LIB = "libmujoco not found next to the mujoco package"
            return _LIB
        mode = getattr(os, "RTLD_NOLOAD", 0) | getattr(os, "RTLD_LOCAL", 0)
        lib = ctypes.CDLL(paths[0], mode=mode)
        lib.mj_version.restype = ctypes.c_int
        if lib.mj_version() != mujoco.mj_version():
            _LIB = (f"{paths[0]} reports version {lib.mj_version()}, the bindings "
                    f"{mujoco.mj_version()}")
            return _LIB
        _LIB = lib
    except (OSError, AttributeError, ValueError, TypeError) as e:
        _LIB = f"MuJoCo C API not reachable through ctypes ({type(e).__name__}: {e})"
    return _LIB


def mujoco_function_address(name: str) -> int | str:
    """Address of a C function of the loaded libmujoco (:func:`mujoco_library`).

    Parameters
    ----------
    name : str
        The C function, e.g. ``"mj_step"``.

    Returns
    -------
    int or str
        Its address, or why it is unavailable.
    """
    lib = mujoco_library()
    if isinstance(lib, str):
        return lib
    try:
        return int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)
    except (AttributeError, TypeError) as e:
        return f"{name} not found in libmujoco ({type(e).__name__}: {e})"


def step_functions() -> np.ndarray | str:
    """Addresses of ``mj_step1`` and ``mj_step2`` in the loaded libmujoco.

    Returns
    -------
    ndarray of int64, shape (2,), or str
        The addresses (the ``fns`` of :func:`mjflap.sim.kernel.run_steps`), or
        why they are unavailable.
    """
    global _API
    if _API is None:
        fns = [mujoco_function_address(n) for n in ("mj_step1", "mj_step2")]
        bad = [f for f in fns if isinstance(f, str)]
        _API = bad[0] if bad else np.array(fns, dtype=np.int64)
    return _API
