"""The simulator: speed and the effect on learning of each mechanism switched off, the accuracy of the
default fidelity against a fine one and against the regulariser's limit eps -> 0, how many rollouts
find their balance, and peak memory."""
from __future__ import annotations

import time

import numpy as np

from benchmarks.common import child_peak_mb, save, table

# fine time steps (graded toward each control step's start) and fine fins
REFERENCE = {"substeps": 12, "grade": 2.0, "fin_grid": (12, 10)}
# each mechanism off, by the option that switches it (crawler or medium)
MECHANISMS = {
    "every mechanism on": {},
    "kinematic joints (no servo)": {"servo": False},
    "rigid fins": {"compliance": False},
    "no cohesion": {"cohesion": False},
    "no granular memory": {"memory": False},
    "homogeneous ground": {"heterogeneity": False},
    "rigid fins on kinematic joints": {"servo": False, "compliance": False},
}


class MemoryLog:
    """learning.runner.RunLog in memory: what a benchmark's learning needs and nothing kept."""

    def rollout(self, rec) -> None:
        pass

    def iteration(self, rec) -> None:
        pass

    def last_iteration(self):
        return None

    def logged_rollouts(self, k):
        return []


def trajectories(H: int, seed: int = 0, scale: float = 0.2):
    from learning.envs import make
    from learning.runner import policy_for

    policy = policy_for(make("sim:poppy"))
    return policy.trajectories(np.random.default_rng(seed).normal(0.0, scale, (H, 4, 10)))


def rate(env_name: str, options: dict, H: int = 200, repeats: int = 3) -> tuple[float, float, float]:
    """(rollouts/s of wall time, CPU ms per rollout, share of valid rollouts) of an H-rollout batch, each
    time the best of the repeats. CPU time (every thread's) is what other work on a shared machine
    disturbs least: two cores give 2000 / (CPU ms) rollouts/s when nothing else runs."""
    from learning.envs import make

    env = make(env_name, **options)
    q = trajectories(H)
    env.rollout(q[:2], np.random.default_rng(0))  # compile and warm up
    best, cpu, valid = np.inf, np.inf, 0.0
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = env.rollout(q, np.random.default_rng(0))
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
        valid = float(out.valid.mean())
    return H / best, 1000.0 * cpu / H, valid


def learned(env_name: str, options: dict, seeds: int, iterations: int = 10) -> list[float]:
    """The final mean-policy reward of GrouPS sessions in the environment (invalid: nan)."""
    from learning.envs import make
    from learning.runner import Runner, RunSpec

    out = []
    for seed in range(seeds):
        env = make(env_name, **options)
        recs = Runner(RunSpec(algo="groups", iterations=iterations, rollouts=20, seed=seed), env, MemoryLog()).run()
        r = recs[-1].mean_reward
        out.append(np.nan if r is None else float(r))
    return out


def accuracy(env_name: str, q: np.ndarray) -> dict:
    """Default fidelity against the fine reference and against eps / 16, over valid rollouts."""
    from learning.envs import make

    rng = lambda: np.random.default_rng(3)  # noqa: E731 - the same ground for every setting
    ref = make(env_name, **REFERENCE).rollout(q, rng())
    default = make(env_name).rollout(q, rng())
    sharp = make(env_name, eps_scale=1 / 16).rollout(q, rng())
    ok = ref.valid & default.valid & sharp.valid
    scale = float(np.mean(np.abs(ref.rewards[ok])))
    return {"env": env_name, "gaits": int(ok.sum()), "mean |reward| (cm)": scale,
            "default vs fine: mean error": float(np.mean(np.abs(default.rewards - ref.rewards)[ok]) / scale),
            "p90 error": float(np.percentile(np.abs(default.rewards - ref.rewards)[ok], 90) / scale),
            "default vs eps/16: mean error": float(np.mean(np.abs(default.rewards - sharp.rewards)[ok]) / scale),
            "mean shift from eps (cm)": float(np.mean((default.rewards - sharp.rewards)[ok]))}


def media_agreement(label: str, options: dict, gaits: int, seed: int = 5) -> dict:
    """How alike the two media rank the same random gaits: Spearman's rho of their rewards over the gaits
    valid in both, whether they pick the same best gait, and the overlap of their ten best."""
    from scipy.stats import spearmanr

    from learning.envs import make

    q = trajectories(gaits, seed=seed, scale=0.3)
    joint = {k: v for k, v in options.items() if k in ("servo", "compliance")}
    poppy = make("sim:poppy", **joint).rollout(q, np.random.default_rng(0))
    desert = make("sim:desert", **options).rollout(q, np.random.default_rng(0))
    ok = poppy.valid & desert.valid
    p, d = np.where(ok, poppy.rewards, -np.inf), np.where(ok, desert.rewards, -np.inf)
    top = lambda r: set(np.argsort(r)[-10:].tolist())  # noqa: E731
    return {"mechanisms": label, "gaits valid in both": f"{int(ok.sum())}/{gaits}",
            "Spearman rho": float(spearmanr(poppy.rewards[ok], desert.rewards[ok]).statistic),
            "same best gait": bool(np.argmax(p) == np.argmax(d)), "top-10 overlap": len(top(p) & top(d)),
            "median desert / poppy reward": float(np.median(desert.rewards[ok] / poppy.rewards[ok]))}


def run(quick: bool = False) -> dict:
    reps, seeds = (1, 2) if quick else (3, 4)
    rows = []
    for label, opts in MECHANISMS.items():
        row = {"mechanisms": label}
        for env in ("sim:poppy", "sim:desert"):
            speed, cpu, valid = rate(env, opts, repeats=reps)
            rewards = learned(env, opts, seeds)
            short = env.split(":")[1]
            row[f"{short} rollouts/s"] = speed
            row[f"{short} CPU ms/rollout"] = cpu
            row[f"{short} valid"] = valid
            row[f"{short} learned (cm)"] = f"{np.nanmean(rewards):.2f} +- {np.nanstd(rewards):.2f}"
        row["desert / poppy time"] = row["desert CPU ms/rollout"] / row["poppy CPU ms/rollout"]
        rows.append(row)
    gaits = 100 if quick else 432
    agree = [media_agreement(label, MECHANISMS[label], gaits) for label in
             ("every mechanism on", "rigid fins on kinematic joints")]
    q = trajectories(40 if quick else 100, seed=1)
    acc = [accuracy(env, q) for env in ("sim:poppy", "sim:desert")]
    peak, _ = child_peak_mb("import numpy as np; from benchmarks.sim import trajectories; "
                            "from learning.envs import make; "
                            "make('sim:desert').rollout(trajectories(200), np.random.default_rng(0))")
    base, _ = child_peak_mb("import numpy, numba, learning.envs")
    head = rows[0]
    two_cores = 2000.0 / head["poppy CPU ms/rollout"]  # rollouts/s on two otherwise idle cores
    ok = two_cores >= 1000 and head["desert / poppy time"] <= 2.0
    md = ("### Simulator\n\nH = 200 random gaits per batch, two threads; rollouts/s in wall time (it falls when "
          "other work shares the machine), CPU ms per rollout over every thread (what two idle cores turn into "
          "2000 / ms rollouts/s), each the best of the repeats; 'desert / poppy time' from CPU time; 'learned': the final mean-policy "
          f"reward of {seeds} GrouPS sessions (10 x 20 + 1 rollouts) learned and executed with the same "
          "physics, mean +- sd; 'valid': rollouts whose every sub-step found its force balance (within 2 % "
          "of the weight).\n\n" + table(rows)
          + f"\nAccuracy of the default fidelity (2 sub-steps, 6 x 5 elements per fin, eps one grain per control "
            f"step) against {REFERENCE['substeps']} graded sub-steps with 12 x 10 elements, and against eps / 16, "
            "errors over the mean |reward| of the valid gaits:\n\n" + table(acc)
          + "\nThe two media on the same random gaits (joint amplitudes drawn with sd 0.3 rad; the ground "
            "differs in kind when the ranks disagree, only in scale when rho is near 1):\n\n" + table(agree)
          + f"\nGoal (set for the rigid fins on kinematic joints the simulator had before servos, bending, "
            f"cohesion and memory) >= 1000 rollouts/s on sim:poppy, sim:desert at most 2x slower; with every "
            f"mechanism on: {two_cores:.0f} rollouts/s on two idle cores ({head['poppy rollouts/s']:.0f} in this "
            f"run's wall time), desert {head['desert / poppy time']:.1f}x "
            f"({'met' if ok else 'not met'}). Peak memory of a 200-rollout desert batch: {peak:.0f} MB "
            f"({base:.0f} MB of it the interpreter, numpy and numba).\n")
    data = {"mechanisms": rows, "media": agree, "accuracy": acc, "peak_mb": peak, "baseline_mb": base}
    save("sim", data)
    return {"markdown": md, **data}


if __name__ == "__main__":
    print(run()["markdown"])
