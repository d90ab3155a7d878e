"""Sample efficiency of GrouPS (both modes) beside PoWER, CMA-ES and random search: same budget
(10 iterations x 20 rollouts + 1 mean execution), same start, same parametrisation (the paper's
basis, Theta 4 x 10), >= 10 seeds; and the time each learner takes per update."""
from __future__ import annotations

import time

import numpy as np

from benchmarks.common import OUT, save, table

LEARNERS = {
    "groups (consistent)": ("groups", {"mode": "consistent"}),
    "groups (faithful)": ("groups", {"mode": "faithful"}),
    "power": ("power", {}),
    "cma": ("cma", {}),
    "random": ("random", {}),
}


def synthetic(kind: str, policy, seed: int):
    """A reward function of theta (N, 4, J), normalised so the start (theta = 0) scores -1."""
    rng = np.random.default_rng(1000 + seed)
    J = policy.J
    if kind == "quadratic":
        target = rng.normal(0.0, 0.25, (4, J))
    else:  # a coupled synergy valley: one latent pattern drives joints of both groups
        Q = np.array([[1.0], [1.0], [0.8], [-0.8]]) * 0.3
        target = Q @ rng.normal(0.0, 1.0, (1, J))
    at = target @ policy.phi
    scale = float(np.mean(at**2))
    noise = 0.05 if kind == "noisy" else 0.0

    def truth(theta):
        a = np.einsum("ndj,jt->ndt", theta, policy.phi)
        return -np.mean((a - at) ** 2, axis=(1, 2)) / scale

    def observed(theta, rng_obs):
        return truth(theta) + noise * rng_obs.standard_normal(len(theta))

    return truth, observed


def run_synthetic(kind: str, name: str, seeds: int, iterations: int = 10, rollouts: int = 20):
    from learning.algos import make_algorithm
    from learning.policy import PeriodicPolicy

    policy = PeriodicPolicy()
    algo, cfg = LEARNERS[name]
    curves, updates = [], []
    for seed in range(seeds):
        truth, observed = synthetic(kind, policy, seed)
        rng = np.random.default_rng(seed)
        learner = make_algorithm(algo, policy, rng, {"rollouts": rollouts, **cfg})
        obs_rng = np.random.default_rng(seed + 10_000)
        curve = []
        for _ in range(iterations):
            theta = learner.ask(rng, rollouts)
            y = observed(theta, obs_rng)
            t0 = time.perf_counter()
            learner.tell(theta, y)
            updates.append(time.perf_counter() - t0)
            curve.append(float(truth(learner.mean()[None])[0]))
        curves.append(curve)
    return np.array(curves), np.array(updates)


def run_sim(name: str, seeds: int, iterations: int = 10, rollouts: int = 20, means: list | None = None):
    """Learning curves and update times on sim:poppy; `means` collects each iteration's mean policy."""
    from learning.algos import make_algorithm
    from learning.envs import make
    from learning.runner import policy_for

    env = make("sim:poppy")
    policy = policy_for(env)
    algo, cfg = LEARNERS[name]
    curves, updates = [], []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        learner = make_algorithm(algo, policy, rng, {"rollouts": rollouts, **cfg})
        curve = []
        for _ in range(iterations):
            theta = learner.ask(rng, rollouts)
            out = env.rollout(policy.trajectories(theta), rng)
            t0 = time.perf_counter()
            learner.tell(theta, out.rewards)
            updates.append(time.perf_counter() - t0)
            curve.append(float(env.rollout(policy.trajectories(learner.mean()[None]), rng).rewards[0]))
            if means is not None:
                means.append(learner.mean())
        curves.append(curve)
    return np.array(curves), np.array(updates)


def summarise(curves: np.ndarray, per_iteration: int = 21) -> dict:
    med = np.median(curves, axis=0)
    q1, q3 = np.percentile(curves, 25, axis=0), np.percentile(curves, 75, axis=0)
    out = {}
    for k in (0, 4, curves.shape[1] - 1):
        out[f"@{(k + 1) * per_iteration}"] = f"{med[k]:.3f} [{q1[k]:.3f}, {q3[k]:.3f}]"
    out["median_last"] = float(med[-1])
    return out


def plot(results: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    kinds = list(results)
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.6 * len(kinds), 3.8), squeeze=False)
    for ax, kind in zip(axes[0], kinds):
        for name, (curves, _) in results[kind].items():
            x = (np.arange(curves.shape[1]) + 1) * 21
            med = np.median(curves, axis=0)
            ax.plot(x, med, marker="o", ms=3, label=name)
            ax.fill_between(x, np.percentile(curves, 25, axis=0), np.percentile(curves, 75, axis=0), alpha=0.15)
        ax.set_title(kind)
        ax.set_xlabel("rollouts")
        ax.set_ylabel("mean-policy objective (median, IQR)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(quick: bool = False) -> dict:
    seeds = 4 if quick else 10
    results: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for kind in ("synergy", "quadratic", "noisy"):
        results[kind] = {name: run_synthetic(kind, name, seeds) for name in LEARNERS}
    results["sim:poppy (cm)"] = {name: run_sim(name, max(3, seeds // 2) if quick else seeds) for name in LEARNERS}
    rows, speed = [], []
    for kind, per in results.items():
        best = max(per, key=lambda n: np.median(per[n][0][:, -1]))
        for name, (curves, updates) in per.items():
            rows.append({"objective": kind, "learner": name, "seeds": len(curves), **summarise(curves),
                         "wins": "best" if name == best else ""})
    for name in LEARNERS:
        ups = np.concatenate([results[k][name][1] for k in ("synergy", "quadratic", "noisy")])
        speed.append({"learner": name, "median_update_ms": 1000 * float(np.median(ups)),
                      "p90_update_ms": 1000 * float(np.percentile(ups, 90))})
    t0 = time.perf_counter()
    run_synthetic("synergy", "groups (consistent)", 1)
    whole = time.perf_counter() - t0
    OUT.mkdir(exist_ok=True)
    plot(results, OUT / "learning_curves.png")
    keys = ["objective", "learner", "seeds", "@21", "@105", "@210", "wins"]
    md = ("### Learning (median [IQR] of the mean-policy objective after 21, 105 and 210 rollouts)\n\n"
          + table(rows, keys) + "\nTime per update (20 rollouts, the paper's sizes):\n\n" + table(speed)
          + f"\nOne whole 10-iteration GrouPS optimisation of the synergy objective: {whole:.2f} s (goal < 1 s). "
          f"Update goal: < 20 ms. Curves: benchmarks/out/learning_curves.png\n")
    data = {"rows": rows, "update_speed": speed, "groups_whole_run_s": whole}
    save("learning", data)
    return {"markdown": md, **data}


if __name__ == "__main__":
    print(run()["markdown"])
