"""Evaluate policies on the Gymnasium environment ``mjflap/Hover-v0`` (README "Closed-loop hover").

Runs episodes of the LQR policy (:func:`mjflap.envs.lqr_policy`) and of the
zero action (open loop) on a vectorised ``mjflap/Hover-v0`` with seeded
resets, and prints the mean return, episode length and final position
error of each as JSON. With ``--train`` it also fits a tiny linear policy
by random search (a few perturbations of the gain matrix around zero,
keeping the best by return) to show the training loop; it is not expected
to reach the LQR in a few iterations.

Usage: ``python scripts/hover_policy.py [--quick] [--json] [--train]``.
``--quick``: 2 environments, 5 wingbeats. Never writes a file.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def evaluate(venv, policy, seed: int, steps: int) -> dict:
    """Mean return, length and final position error of one seeded batch of episodes."""
    obs, _ = venv.reset(seed=seed)
    n = obs.shape[0]
    ret, length, alive = np.zeros(n), np.zeros(n, int), np.ones(n, bool)
    err = np.zeros(n)
    for _ in range(steps):
        obs, r, term, trunc, info = venv.step(policy(obs))
        ret += np.where(alive, r, 0.0)
        length += alive
        err = np.where(alive, info["position_error_m"], err)
        alive &= ~(term | trunc)
        if not alive.any():
            break
    return {"mean_return": float(ret.mean()), "mean_length": float(length.mean()),
            "mean_final_position_error_m": float(err.mean()), "episodes": int(n)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 environments, 5 wingbeats")
    ap.add_argument("--json", action="store_true", help="print JSON (always JSON)")
    ap.add_argument("--envs", type=int, default=4, help="vectorised environments")
    ap.add_argument("--wingbeats", type=int, default=100, help="episode length")
    ap.add_argument("--seed", type=int, default=0, help="reset seed")
    ap.add_argument("--train", action="store_true", help="random-search a linear policy")
    args = ap.parse_args()
    import mjflap.envs as envs

    t0 = time.perf_counter()
    n, beats = (2, 5) if args.quick else (args.envs, args.wingbeats)
    venv = envs.make_vector(n, max_wingbeats=beats)
    env0 = venv.envs[0]
    lqr = envs.lqr_policy(env0)
    out = {"env": envs.ENV_ID, "envs": n, "wingbeats": beats, "seed": args.seed,
           "lqr": evaluate(venv, lqr, args.seed, beats),
           "zero_action": evaluate(venv, lambda o: np.zeros((o.shape[0], 5)), args.seed, beats)}
    if args.train:
        rng = np.random.default_rng(args.seed)
        best_w, best = np.zeros((5, 19)), out["zero_action"]["mean_return"]
        for _ in range(2 if args.quick else 20):
            w = best_w + 0.1 * rng.standard_normal(best_w.shape)
            score = evaluate(venv, lambda o, w=w: np.clip(o @ w.T, -1, 1), args.seed,
                             beats)["mean_return"]
            if score > best:
                best_w, best = w, score
        out["random_search_linear"] = {"mean_return": best}
    out["elapsed_s"] = time.perf_counter() - t0
    venv.close()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
