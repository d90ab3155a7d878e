"""CMA-ES (pycma) and random search against the Gymnasium environment `chelonia/Poppy-v0`, at equal budget.

    python examples/gym_cma.py                    # 8 x 10 trials each, the default design on poppy seeds
    python examples/gym_cma.py --env chelonia/Desert-v0 --design 5254b1 --generations 20

Each trial is one episode: the action is the periodic policy's coefficients (in units of each joint's
range), the reward the forward displacement in cm (chelonia.gym). CMA-ES starts at the neutral pose
(action 0) with a spread of 0.15 rad over the joints' mean range, as chelonia's own learners
(README, `init_std`); random search draws every trial from the same Gaussian. Trials without a
quasi-static balance (info["valid"] False) are given to CMA-ES as infeasible (NaN) and skipped by the
random search. Needs gymnasium: pip install 'chelonia[gym]'.
"""

from __future__ import annotations

import argparse

import cma
import gymnasium as gym
import numpy as np

import chelonia.gym  # noqa: F401  (registers chelonia/Poppy-v0 and chelonia/Desert-v0)

INIT_STD_RAD = 0.15  # chelonia's learners' initial spread per coefficient (README, "init_std")


def episode(env: gym.Env, action: np.ndarray, seed: int) -> float:
    """The reward of one trial, NaN if it was not a valid measurement."""
    env.reset(seed=seed)
    _, reward, _, _, info = env.step(np.clip(action, -1.0, 1.0))
    return float(reward) if info["valid"] else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="chelonia/Poppy-v0")
    ap.add_argument("--design", default=None, help="a design tag, folder or design.json (default design if absent)")
    ap.add_argument("--generations", type=int, default=10)
    ap.add_argument("--popsize", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    env = gym.make(args.env, design=args.design)
    base = env.unwrapped
    sigma = INIT_STD_RAD / float(np.mean(base.limits[:, 1] - base.limits[:, 0]))  # in action units
    dim = env.action_space.shape[0]
    budget = args.generations * args.popsize

    es = cma.CMAEvolutionStrategy(
        np.zeros(dim), sigma, {"popsize": args.popsize, "seed": args.seed + 1, "bounds": [-1, 1], "verbose": -9}
    )
    best_cma, trial = -np.inf, 0
    while trial < budget:
        xs = es.ask()
        rewards = [episode(env, x, args.seed + trial + i) for i, x in enumerate(xs)]
        trial += len(xs)
        es.tell(xs, [-r for r in rewards])  # pycma minimises; NaN marks an infeasible trial
        best_cma = max([best_cma, *[r for r in rewards if np.isfinite(r)]])
        print(f"cma-es  trials {trial:4d}: best {best_cma:6.2f} cm, this generation {np.nanmean(rewards):6.2f} cm")

    rng = np.random.default_rng(args.seed)
    rewards = [episode(env, rng.normal(0.0, sigma, dim), args.seed + k) for k in range(budget)]
    valid = [r for r in rewards if np.isfinite(r)]
    best_random = max(valid) if valid else float("nan")
    print(f"random  trials {budget:4d}: best {best_random:6.2f} cm ({len(valid)} valid)")
    print(f"{args.env}: CMA-ES best {best_cma:.2f} cm, random search best {best_random:.2f} cm, {budget} trials each")


if __name__ == "__main__":
    main()
