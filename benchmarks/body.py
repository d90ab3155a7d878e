"""The body in the ground: the planar body (model 2) beside the six-degree-of-freedom one (`body="rigid6"`)
on the same gaits, in one run — speed, how many rollouts find their balance, Newton iterations, the body's
pitch and roll, how much of a stroke the fins hold, the reward's elasticity to the fins' force alone and to
the whole ground's, the fins A-D ranked on poppy as designed and with their depth matched, and how alike
the two media rank random gaits when invalid gaits are counted (ranked last), not dropped."""
from __future__ import annotations

import time

import numpy as np

from benchmarks.common import save, table
from benchmarks.sim import MemoryLog, trajectories

BODIES = ("planar", "rigid6")
FINS = {"A": "caretta", "B": "rectangle", "C": "natator", "D": "ellipse"}


def batch(env_name: str, body: str, q: np.ndarray) -> dict:
    """Validity, iterations, attitude and hold share of one batch of gaits q (its speed: `timed`)."""
    from learning.envs import make

    env = make(env_name, body=body)
    out = env.rollout(q, np.random.default_rng(0))
    res = env.last
    span = lambda a: np.degrees(a.max(axis=1) - a.min(axis=1))  # noqa: E731 - per rollout
    return {"env": env_name, "body": body, "CPU ms/rollout": float("nan"), "valid": f"{int(out.valid.sum())}/{len(q)}",
            "Newton iters/sub-step": float(res.iterations.mean()),
            "p90 iters": float(np.percentile(res.iterations, 90)),
            "pitch range (deg, median)": float(np.median(span(res.pose[:, :, 4]))),
            "roll range (deg, median)": float(np.median(span(res.pose[:, :, 3]))),
            "hold share (median)": float(np.nanmedian(res.hold_share())),
            "_rewards": out.rewards, "_valid": out.valid}


def timed(env_name: str, q: np.ndarray, repeats: int = 5) -> dict[str, float]:
    """CPU ms per rollout of each body on the same gaits: the bodies taking turns, each its best of
    `repeats` (a busy machine only ever slows a batch down)."""
    from learning.envs import make

    envs = {body: make(env_name, body=body) for body in BODIES}
    for env in envs.values():
        env.rollout(q[:2], np.random.default_rng(0))  # compile and warm up
    best = dict.fromkeys(envs, np.inf)
    for _ in range(repeats):
        for body, env in envs.items():
            c0 = time.process_time()
            env.rollout(q, np.random.default_rng(0))
            best[body] = min(best[body], 1000.0 * (time.process_time() - c0) / len(q))
    return best


def rank_agreement(poppy: dict, desert: dict) -> float:
    """Spearman's rho of the two media's rewards over every gait, an invalid one ranked below all."""
    from scipy.stats import spearmanr

    low = lambda b: np.where(b["_valid"], b["_rewards"], -1e9)  # noqa: E731
    return float(spearmanr(low(poppy), low(desert)).statistic)


def morphology(fin: str, lift_mm: float = 0.0):
    """The default design with fin `fin`, its fin joint raised by lift_mm."""
    import dataclasses

    from chelonia.design import CrawlerDesign
    from chelonia.model.morphology import morphology_of

    m = morphology_of(CrawlerDesign().with_fin(fin))
    x, y, z = m.fin_joint_mm
    return dataclasses.replace(m, fin_joint_mm=(x, y, z + lift_mm))


def lowest_mm(m) -> float:
    """The fin's lowest point (mm, body frame) with its joint at its lowest angle and the base at 0."""
    import learning.sim.kernel as K
    from learning.sim.crawler import Crawler
    from learning.sim.media import medium

    c = Crawler(m, medium("poppy"))
    Fr, Rb, Rf, p, n, G = (np.empty(15), np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3),
                           np.empty((3, 2 + K.MAX_MODES)))
    K.limb_frame(c.geo, m.limits_rad[0][0], 0.0, Fr, Rb, Rf)
    zs = []
    for v in np.asarray(m.fin_mm) / 10.0:
        K.limb(c.geo, Fr, 0, np.ascontiguousarray(v), np.zeros(K.MAX_MODES), 0, np.zeros(1), np.zeros(1), p, n, G)
        zs.append(p[2])
    return 10.0 * min(zs)


def learn(m, body: str, seeds: int, iterations: int) -> tuple[list[float], list[np.ndarray]]:
    """Final mean-policy rewards (invalid: nan) and mean policies of GrouPS sessions on poppy."""
    from learning.runner import Runner, RunSpec
    from learning.sim.env import SimEnv

    rewards, thetas = [], []
    for seed in range(seeds):
        env = SimEnv.create("poppy", m, body=body)
        recs = Runner(RunSpec(algo="groups", iterations=iterations, rollouts=20, seed=seed), env, MemoryLog()).run()
        r = recs[-1].mean_reward
        rewards.append(np.nan if r is None else float(r))
        thetas.append(recs[-1].mean_theta)
    return rewards, thetas


def elasticities(m, body: str, thetas: list[np.ndarray]) -> dict:
    """d ln(reward) / d ln(scale) of the learned mean gaits for the fins' force alone and for the whole
    ground's zeta, from scales 0.9 and 1.1; the hold share and overload share of those gaits."""
    from learning.runner import policy_for
    from learning.sim.env import SimEnv

    base = SimEnv.create("poppy", m, body=body)
    q = policy_for(base).trajectories(np.stack(thetas))
    out = {}
    for label, key in (("fins' force", "fin_force_scale"), ("ground's zeta", "zeta_factor")):
        r = [SimEnv.create("poppy", m, body=body, **{key: s}).rollout(q, np.random.default_rng(0)) for s in (0.9, 1.1)]
        ok = r[0].valid & r[1].valid & (r[0].rewards > 0) & (r[1].rewards > 0)
        out[f"elasticity to the {label}"] = float(np.mean(np.log(r[1].rewards[ok] / r[0].rewards[ok])) / np.log(1.1 / 0.9))
    one = base.rollout(q, np.random.default_rng(0))
    out["hold share (learned)"] = float(np.nanmean(base.last.hold_share()))
    out["time above 1/5 stall"] = float(np.mean([i.get("overload_share", np.nan) for i in one.info]))
    return out


def fin_ranking(seeds: int, iterations: int) -> tuple[list[dict], list[dict]]:
    """Fins A-D learned on poppy, as designed and depth-matched (each fin raised so its lowest point is
    fin A's), per body; and the elasticities of fin A's learned gaits."""
    lows = {k: lowest_mm(morphology(v)) for k, v in FINS.items()}
    rows, elastic = [], []
    for body in BODIES:
        for matched in (False, True):
            row = {"body": body, "fins": "depth-matched" if matched else "as designed"}
            for k, fin in FINS.items():
                lift = lows[k] - lows["A"] if matched else 0.0
                m = morphology(fin, -lift)
                rewards, thetas = learn(m, body, seeds, iterations)
                row[f"{k} (cm)"] = f"{np.nanmean(rewards):.2f} +- {np.nanstd(rewards):.2f}"
                row[f"_{k}"] = float(np.nanmean(rewards))
                if k == "A" and not matched:
                    elastic.append({"body": body, **elasticities(m, body, thetas)})
            order = sorted(FINS, key=lambda k: -row[f"_{k}"])
            row["ranking"] = " > ".join(order)
            rows.append(row)
    return rows, elastic


def run(quick: bool = False) -> dict:
    gaits, seeds, iterations = (40, 2, 5) if quick else (200, 3, 10)
    q = trajectories(gaits, seed=7, scale=0.3)
    batches = {(env, body): batch(env, body, q) for env in ("sim:poppy", "sim:desert") for body in BODIES}
    repeats = 3 if quick else 5
    for env in ("sim:poppy", "sim:desert"):
        for body, ms in timed(env, q, repeats).items():
            batches[(env, body)]["CPU ms/rollout"] = ms
    speed = [{k: v for k, v in b.items() if not k.startswith("_")} for b in batches.values()]
    ratio = batches[("sim:poppy", "rigid6")]["CPU ms/rollout"] / batches[("sim:poppy", "planar")]["CPU ms/rollout"]
    agree = [{"body": body, "Spearman rho, invalid ranked last":
              rank_agreement(batches[("sim:poppy", body)], batches[("sim:desert", body)])} for body in BODIES]
    ranks, elastic = fin_ranking(seeds, iterations)
    ranks = [{k: v for k, v in r.items() if not k.startswith("_")} for r in ranks]
    md = ("### The body in the ground\n\n"
          f"{gaits} random gaits (joint amplitudes sd 0.3 rad, one draw), both bodies side by side in one run; CPU ms "
          f"per rollout over every thread, the bodies taking turns, each its best of {repeats} batches; 'valid': rollouts whose every sub-step found its balance; pitch and "
          "roll: the median over rollouts of each rollout's range; 'hold share': the share of stroke time (a "
          "fin pushing the body forward by > 1 % of its weight) in which the stroking fin's immersed area moves "
          "through the grains less than half as far as its stroke.\n\n" + table(speed)
          + f"\nrigid6 / planar CPU time on poppy: {ratio:.2f}x (the goal: at most 1.5x).\n\n"
          "The media's agreement on the same gaits, invalid gaits counted:\n\n" + table(agree)
          + f"\nFins A-D learned on poppy ({seeds} GrouPS sessions of {iterations} x 20 + 1 rollouts each; final "
            "mean-policy reward, mean +- sd), as designed and with each fin's joint raised so that its lowest "
            "point (fin joint at its lowest angle) is fin A's:\n\n" + table(ranks)
          + "\nWhat fin A's learned gaits hear (elasticity d ln reward / d ln scale, from scales 0.9 and 1.1 of "
            "the RFT force on the fins alone and of the whole ground's zeta; the hold share and the time some "
            "joint works above 1/5 of its stall torque, the XL-320's continuous-duty guideline):\n\n"
          + table(elastic))
    data = {"batches": speed, "cpu_ratio": ratio, "media": agree, "fins": ranks, "elasticity": elastic}
    save("body", data)
    return {"markdown": md, **data}


if __name__ == "__main__":
    print(run()["markdown"])
