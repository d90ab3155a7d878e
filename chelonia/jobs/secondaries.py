"""A co-design candidate's secondary objectives, and the Pareto front of a study over its score and them.

Every candidate records all three (they cost nothing beyond what making and learning it computes):
- `mass`: the robot's estimated mass in g (BUILD.md's mass budget: laminate, servos, horns, payload);
- `laser`: the estimated laser time in min of every sheet of the design (BUILD.md's cut effort);
- `torque`: the peak joint torque of the learned gait as a share of the servo's stall torque at the
  supply: the largest over the sessions and media of the final mean policy's trial (the simulator's
  `stall_share`), the trial that the score is the reward of.

`--pareto mass,laser,torque` names those the study's front is over, with the score. The search stays
single-objective (TPE on the score) and the front is the non-dominated set of the recorded candidates,
not Optuna's multi-objective sampler: the score is what the fin is searched for, and with a few tens of
candidates a multi-objective sampler spreads them along the front, leaving fewer near the best gait;
the secondaries are known for every candidate anyway, so the front of any subset of them can be drawn
afterwards, and the replay that resumes a study stays the one it is. The front itself is Optuna's
(`Study.best_trials` of a multi-objective study holding the candidates as finished trials).
"""

from __future__ import annotations

from dataclasses import dataclass

import optuna
from optuna.distributions import IntDistribution

from chelonia.errors import UserError
from chelonia.store.ledger import Ledger
from chelonia.store.studies import Candidate


@dataclass(frozen=True)
class Secondary:
    name: str
    unit: str
    help: str


SECONDARIES = {
    s.name: s
    for s in (
        Secondary("mass", "g", "estimated robot mass"),
        Secondary("laser", "min", "estimated laser time of every sheet"),
        Secondary("torque", "x stall", "peak joint torque of the learned gait / servo stall torque"),
    )
}


def parse_pareto(text: str | None) -> list[str]:
    """`mass,laser,torque` as the names of the front's secondary objectives; UserError naming what is wrong."""
    if text is None:
        return []
    names = [n.strip() for n in text.split(",")]
    allowed = ", ".join(SECONDARIES)
    bad = next((n for n in names if n not in SECONDARIES), None)
    if bad is not None:
        raise UserError(f"--pareto {text}: {bad!r} is not a secondary objective; name some of {allowed}")
    if len(set(names)) != len(names):
        raise UserError(f"--pareto {text}: names an objective twice; name some of {allowed}, each once")
    return names


def peak_torque_share(ledger: Ledger, run_ids: list[str]) -> float | None:
    """The largest stall share of the final mean-policy trials of `run_ids` (None when no run has one)."""
    shares = []
    for rid in run_ids:
        its = ledger.iterations(rid)
        if not its:
            continue
        mean = [r for r in ledger.rollouts(rid, its[-1]["k"]) if r["kind"] == "mean" and r["valid"]]
        if mean and "stall_share" in mean[-1]["info"]:
            shares.append(float(mean[-1]["info"]["stall_share"]))
    return max(shares) if shares else None


def measure(mass_g: float, cut_time_s: float, ledger: Ledger, run_ids: list[str]) -> dict[str, float | None]:
    return {"mass": mass_g, "laser": round(cut_time_s / 60.0, 3), "torque": peak_torque_share(ledger, run_ids)}


def pareto_front(cands: list[Candidate], names: list[str]) -> list[Candidate]:
    """The scored candidates no other beats in the score (higher) and every named secondary (lower) at
    once, in candidate order; a candidate missing one of the secondaries is left out."""
    known = [c for c in cands if c.feasible and all(c.secondary.get(n) is not None for n in names)]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=["maximize"] + ["minimize"] * len(names))
    dist = {"n": IntDistribution(0, max([c.n for c in known], default=0))}
    for c in known:
        study.add_trial(
            optuna.trial.create_trial(
                params={"n": c.n}, distributions=dist, values=[c.score] + [c.secondary[n] for n in names]
            )
        )
    front = {t.params["n"] for t in study.best_trials} if known else set()
    return [c for c in known if c.n in front]
