"""Per-step cost of the simulation (issue: MuJoCo simulation layer, item 6).

    python scripts/bench_step.py [--json] [--steps 20000] [--repeat 7] [--components]
                                 [--quick]

Measured side by side in one run, on the same hawkmoth model and state:

* ``bare_us``: ``mujoco.mj_step`` alone (no controls, no aerodynamics), called
  from Python;
* ``aero_us``: the full step -- ``mj_step1``, actuation + aerodynamics +
  injection + recording + divergence checks, ``mj_step2`` -- on the path that
  :meth:`mjflap.sim.Simulation.run` and ``mjflap fly`` take: the compiled
  chunked loop (:meth:`~mjflap.sim.Simulation.advance`, MuJoCo's C API called
  from numba), amortised over the block; free body from the hover keyframe, so
  the moving-pivot strip path (:data:`mjflap.sim.STRIPS` strips) is timed;
* ``aero_step_us``: the same through the per-step Python path
  (:meth:`~mjflap.sim.Simulation.step`, what observers with ``on_step`` get);
* ``aero_fixed_us`` / ``aero_fixed_step_us``: both with the body held
  (still-air lumped path);
* ``bare_c_us`` (reference only): ``mj_step`` in a compiled loop through the
  C API, i.e. ``bare_us`` without the Python call.

``overhead_ratio = (aero_us - bare_us) / bare_us`` (the chunked path, the one
``run()`` uses), ``overhead_ratio_step`` the same for the per-step path, the
``_fixed`` ones for the held body (against the same free-model ``bare_us``).
Each figure is the best of ``--repeat`` timed blocks of ``--steps`` steps (the
minimum is the least disturbed by other processes).

``actuation_apply_us``: one :meth:`mjflap.sim.Actuation.apply` from Python
(the controls alone, as the per-step path with non-Fourier kinematics and the
tracking tests call it; ~2 us measured, ``actuation_apply_ok`` says whether it
is within the old test's loose 20 us bound).

``--components`` adds ``kernel_ns``: the compiled kernel alone
(:func:`mjflap.sim.kernel.step_kernel`, free body, one fixed state, called in a
compiled loop), in total and split by switching parts off: ``actuation``
(controls), ``strips`` (the strip loop of both wings), ``rest`` (checks,
state reads, frame transforms, coefficients, injection, recording).

``--quick`` runs the same measurements at a tiny size (a smoke test: seconds,
numbers not meaningful). Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco

from mjflap.jit import njit
from mjflap.sim.actuation import Actuation
from mjflap.sim.kernel import I_ACTFAST, I_NSTRIP, step_kernel
from mjflap.sim.libmujoco import call_void_pp, mujoco_function_address
from mjflap.sim.simulation import load_simulation

#: the bound test_apply_is_fast used to assert (loose, for shared CI machines)
APPLY_BOUND_US = 20.0


@njit()
def _c_loop(fn, mptr, dptr, n):  # pragma: no cover - compiled
    for _ in range(n):
        call_void_pp(fn, mptr, dptr)


@njit(_nrt=False)
def _kernel_loop(n, buf, warn, ip, fp, ws, rec):  # pragma: no cover - compiled
    s = 0
    for i in range(n):
        s += step_kernel(1e-7 * i, 0, buf, warn, ip, fp, ws, rec)
    return s


def kernel_components(steps: int, repeat: int, rounds: int = 3) -> dict[str, float]:
    """Per-call time of the compiled kernel [ns], total and by part."""
    sim = load_simulation()
    sim.advance(100)
    mujoco.mj_step1(sim.model, sim.data)
    buf, warn, ip, fp, ws = sim.injector.kernel_args
    rec = sim.recorded(0, 1)  # the kernel writes row 0 (k = 0) on every call

    def timed(ipv) -> float:
        args = (buf, warn, ipv, fp, ws, rec)
        _kernel_loop(10, *args)
        best = float("inf")
        for _ in range(repeat):
            t0 = time.perf_counter()
            _kernel_loop(steps, *args)
            best = min(best, (time.perf_counter() - t0) / steps)
        return best * 1e9

    no_act = ip.copy()
    no_act[I_ACTFAST] = 0
    bare = no_act.copy()
    bare[I_NSTRIP] = 0
    res = {k: [] for k in ("total", "no_act", "bare")}
    for _ in range(rounds):
        for k, v in (("total", ip.copy()), ("no_act", no_act), ("bare", bare)):
            res[k].append(timed(v))
    t, a, b = (min(res[k]) for k in ("total", "no_act", "bare"))
    out = {"total": t, "actuation": t - a, "strips": a - b, "rest": b,
           "strips_per_wing": int(ip[I_NSTRIP])}
    sim.reset()
    return out


def best_of(fn, steps: int, repeat: int, setup=None) -> float:
    """Minimum over ``repeat`` blocks of the mean time of one call [us];
    ``setup`` runs, untimed, before each block."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        best = min(best, (time.perf_counter() - t0) / steps)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--components", action="store_true",
                    help="also time the compiled kernel by part (kernel_ns)")
    ap.add_argument("--quick", action="store_true",
                    help="tiny size (smoke test, numbers not meaningful); implies --components")
    args = ap.parse_args()
    rounds = 3
    if args.quick:
        args.steps, args.repeat, args.components, rounds = 200, 1, True, 1

    sim = load_simulation()
    held = load_simulation(fixed_body=True)
    model, data = sim.model, mujoco.MjData(sim.model)
    mujoco.mj_resetDataKeyframe(model, data, 0)

    def bare() -> None:
        mujoco.mj_step(model, data)

    def restart(s):
        def setup() -> None:  # bounded trajectory buffer, room for the block
            s.reset()
            s.reserve(args.steps + 2)
        return setup

    def aero_step() -> None:
        sim.step()

    def aero_fixed_step() -> None:
        held.step()

    for s in (sim, held):
        if s.fast_path():
            raise SystemExit(f"the chunked path is not available: {s.fast_path()}")

    def chunked(s, steps):
        def block():  # one call advances the whole block (timed per step below)
            s.advance(steps)
        return block

    step_c = mujoco_function_address("mj_step")

    def bare_c_block() -> None:
        _c_loop(step_c, model._address, data._address, args.steps)

    def best_block(fn, setup=None) -> float:
        if setup is not None:
            setup()
        fn()
        best = float("inf")
        for _ in range(args.repeat):
            if setup is not None:
                setup()
            t0 = time.perf_counter()
            fn()
            best = min(best, (time.perf_counter() - t0) / args.steps)
        return best * 1e6

    act = Actuation(model, sim.kinematics)
    act_data = mujoco.MjData(model)

    def apply() -> None:
        act.apply(act_data)

    # interleave the measurements so that machine load affects all alike
    res = {k: [] for k in ("bare_us", "aero_us", "aero_step_us", "aero_fixed_us",
                           "aero_fixed_step_us", "bare_c_us", "actuation_apply_us")}
    for _ in range(rounds):
        res["bare_us"].append(best_of(bare, args.steps, args.repeat))
        res["aero_us"].append(best_block(chunked(sim, args.steps), restart(sim)))
        res["aero_step_us"].append(best_of(aero_step, args.steps, args.repeat, restart(sim)))
        res["aero_fixed_us"].append(best_block(chunked(held, args.steps), restart(held)))
        res["aero_fixed_step_us"].append(best_of(aero_fixed_step, args.steps, args.repeat,
                                                 restart(held)))
        res["bare_c_us"].append(best_block(bare_c_block))
        res["actuation_apply_us"].append(best_of(apply, args.steps, args.repeat))
    out = {k: min(v) for k, v in res.items()}
    b = out["bare_us"]
    out["overhead_ratio"] = (out["aero_us"] - b) / b
    out["overhead_ratio_step"] = (out["aero_step_us"] - b) / b
    out["overhead_ratio_fixed"] = (out["aero_fixed_us"] - b) / b
    out["overhead_ratio_fixed_step"] = (out["aero_fixed_step_us"] - b) / b
    out["overhead_ratio_vs_bare_c"] = (out["aero_us"] - out["bare_c_us"]) / out["bare_c_us"]
    out["path"] = "overhead_ratio: chunked compiled path (Simulation.run / mjflap fly)"
    out["mujoco_version"] = mujoco.__version__
    out["timestep_s"] = float(model.opt.timestep)
    out["actuation_apply_ok"] = out["actuation_apply_us"] < APPLY_BOUND_US
    out["quick"] = bool(args.quick)
    if args.components:
        out["kernel_ns"] = kernel_components(5 * args.steps, args.repeat, rounds)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"bare mj_step (Python call)     {out['bare_us']:7.2f} us")
        print(f"bare mj_step (compiled loop)   {out['bare_c_us']:7.2f} us")
        for name, key, r in (("free, chunked (run)", "aero_us", "overhead_ratio"),
                             ("free, per-step step()", "aero_step_us", "overhead_ratio_step"),
                             ("held, chunked (run)", "aero_fixed_us", "overhead_ratio_fixed"),
                             ("held, per-step step()", "aero_fixed_step_us",
                              "overhead_ratio_fixed_step")):
            print(f"full step, {name:22s} {out[key]:7.2f} us  overhead {out[r]:.2f}")
        print(f"Actuation.apply (Python call)  {out['actuation_apply_us']:7.2f} us  "
              f"({'within' if out['actuation_apply_ok'] else 'OVER'} the {APPLY_BOUND_US:g} us "
              "bound)")
        if args.components:
            k = out["kernel_ns"]
            print("kernel alone (free body) " + ", ".join(
                f"{n} {k[n]:.0f} ns" for n in ("total", "actuation", "strips", "rest")))


if __name__ == "__main__":
    main()
