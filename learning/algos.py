"""One way to build a learner by name, with its config from plain values (as stored in the ledger)."""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from learning.baselines import Cma, CmaConfig, Power, PowerConfig, RandomConfig, RandomSearch
from learning.groups import GrouPS, GroupsConfig
from learning.policy import PeriodicPolicy

ALGORITHMS = ("groups", "power", "cma", "random")
CONFIGS = {"groups": GroupsConfig, "power": PowerConfig, "cma": CmaConfig, "random": RandomConfig}


def config_of(name: str, values: dict[str, Any] | None = None):
    if name not in CONFIGS:
        raise ValueError(f"algorithm {name!r}: must be one of {', '.join(ALGORITHMS)}")
    cls = CONFIGS[name]
    values = dict(values or {})
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"{name} config: unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(known))}")
    if "groups" in values:
        values["groups"] = tuple(tuple(g) for g in values["groups"])
    return cls(**values)


def make_algorithm(name: str, policy: PeriodicPolicy, rng: np.random.Generator,
                   config: dict[str, Any] | None = None, mean0: np.ndarray | None = None):
    """A learner with ask(rng) / tell(theta, rewards) / mean() / state() / load_state()."""
    cfg = config_of(name, config)
    if name == "groups":
        return GrouPS(policy, cfg, rng=rng, mean0=mean0)
    if name == "power":
        return Power(policy, cfg, mean0=mean0)
    if name == "cma":
        return Cma(policy, cfg, rng=rng, mean0=mean0)
    return RandomSearch(policy, cfg, mean0=mean0)


def config_dict(cfg) -> dict[str, Any]:
    out = dataclasses.asdict(cfg)
    return {k: [list(g) for g in v] if k == "groups" else v for k, v in out.items()}
