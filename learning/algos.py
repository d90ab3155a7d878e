"""One way to build a learner by name, with its config from plain values (as stored in the ledger,
given on the command line or in a TOML file).

A run's config is one flat dict: the policy's options (T, J, basis) and the learner's fields
(learning.groups.GroupsConfig, learning.baselines.PowerConfig, CmaConfig, RandomConfig). Every
value is checked against its field's type and range; a ValueError names the option."""
from __future__ import annotations

import dataclasses
import tomllib
import typing
from pathlib import Path
from typing import Any

import numpy as np

from learning.baselines import Cma, CmaConfig, Power, PowerConfig, RandomConfig, RandomSearch
from learning.groups import GrouPS, GroupsConfig
from learning.policy import BASES, PeriodicPolicy

ALGORITHMS = ("groups", "power", "cma", "random")
CONFIGS = {"groups": GroupsConfig, "power": PowerConfig, "cma": CmaConfig, "random": RandomConfig}
POLICY_OPTIONS: dict[str, Any] = {"T": 20, "J": 10, "basis": "paper"}  # the paper's policy
POLICY_TYPES = {"T": int, "J": int, "basis": str}


def _check_type(key: str, value: Any, kind: Any) -> Any:
    """value as the field's type, or ValueError naming the option."""
    args = typing.get_args(kind)
    if type(None) in args:
        if value is None:
            return None
        kind = next(a for a in args if a is not type(None))
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"{key} = {value!r}: must be true or false")
    if kind is int:
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            return int(value)
        raise ValueError(f"{key} = {value!r}: must be an integer")
    if kind is float:
        if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
            if not np.isfinite(value):
                raise ValueError(f"{key} = {value!r}: must be a finite number")
            return float(value)
        raise ValueError(f"{key} = {value!r}: must be a number")
    if kind is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"{key} = {value!r}: must be a string")
    # the joint groups: a list of lists of joint indices
    try:
        return tuple(tuple(_check_type(key, j, int) for j in g) for g in value)
    except (TypeError, ValueError):
        raise ValueError(f"{key} = {value!r}: must be a list of lists of joint indices, e.g. [[0, 1], [2, 3]]") from None


def _fields(name: str) -> dict[str, Any]:
    if name not in CONFIGS:
        raise ValueError(f"algorithm {name!r}: must be one of {', '.join(ALGORITHMS)}")
    cls = CONFIGS[name]
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def split_config(name: str, values: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """(policy options, learner options) of a run config, each checked for its type."""
    fields = _fields(name)
    policy, learner = dict(POLICY_OPTIONS), {}
    for key, value in (values or {}).items():
        if key in POLICY_TYPES:
            policy[key] = _check_type(key, value, POLICY_TYPES[key])
        elif key in fields:
            learner[key] = _check_type(key, value, fields[key])
        else:
            known = sorted(set(fields) | set(POLICY_TYPES))
            raise ValueError(f"unknown option {key!r} for {name}; known: {', '.join(known)}")
    if policy["basis"] not in BASES:
        raise ValueError(f"basis = {policy['basis']!r}: must be one of {', '.join(BASES)}")
    return policy, learner


def config_of(name: str, values: dict[str, Any] | None = None):
    """The learner's config dataclass (policy options are checked and left out)."""
    _, learner = split_config(name, values)
    return CONFIGS[name](**learner)


def config_dict(cfg) -> dict[str, Any]:
    out = dataclasses.asdict(cfg)
    return {k: [list(g) for g in v] if k == "groups" else v for k, v in out.items()}


def full_config(name: str, values: dict[str, Any] | None = None) -> dict[str, Any]:
    """The complete config of a run (every default filled in), checked: what the ledger stores."""
    policy, learner = split_config(name, values)
    PeriodicPolicy(T=policy["T"], J=policy["J"], basis=policy["basis"])  # refuses aliasing bases
    return {**policy, **config_dict(CONFIGS[name](**learner))}


def policy_options(values: dict[str, Any] | None) -> dict[str, Any]:
    """T, J and basis of a run config (the paper's where absent)."""
    return {k: (values or {}).get(k, v) for k, v in POLICY_OPTIONS.items()}


def parse_value(text: str) -> Any:
    """A command-line value: a TOML literal (3, 0.2, true, [[0, 1], [2, 3]], "x") or a bare word."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: list[str]) -> dict[str, Any]:
    """key=value strings as a dict; ValueError for an item without '='."""
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{item!r}: expected key=value")
        out[key.strip()] = parse_value(text.strip())
    return out


MAX_CONFIG_BYTES = 2**20  # a learner options file is a few lines


def load_config_file(path: Path, name: str) -> dict[str, Any]:
    """Options from a TOML file: top-level keys, and those of a table named after the algorithm
    (e.g. [groups]) over them; tables for the other algorithms are ignored."""
    try:
        size = Path(path).stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ValueError(f"{size} bytes; a learner options file is at most {MAX_CONFIG_BYTES // 2**10} KiB")
        data = tomllib.loads(Path(path).read_text())
    except OSError as e:
        raise ValueError(f"cannot read it ({e.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"not valid TOML ({e})") from None
    except RecursionError:
        raise ValueError("not valid TOML (nested too deeply)") from None
    top = {k: v for k, v in data.items() if not (isinstance(v, dict) and k in ALGORITHMS)}
    return {**top, **data.get(name, {})}


def make_algorithm(name: str, policy: PeriodicPolicy, rng: np.random.Generator,
                   config: dict[str, Any] | None = None, mean0: np.ndarray | None = None):
    """A learner with ask(rng) / tell(theta, rewards, valid) / mean() / state() / load_state()."""
    cfg = config_of(name, config)
    if name == "groups":
        return GrouPS(policy, cfg, rng=rng, mean0=mean0)
    if name == "power":
        return Power(policy, cfg, mean0=mean0)
    if name == "cma":
        return Cma(policy, cfg, rng=rng, mean0=mean0)
    return RandomSearch(policy, cfg, mean0=mean0)


def changed_options(name: str, config: dict[str, Any]) -> dict[str, Any]:
    """The options of a stored run config that differ from the defaults (for its mode and population)."""
    base: dict[str, Any] = {k: config[k] for k in ("rollouts", "mode") if k in config}
    try:
        defaults = full_config(name, base)
    except ValueError:  # a config from another version: show it all
        return dict(config)
    out = {k: v for k, v in config.items() if k != "rollouts" and defaults.get(k) != v}
    if "mode" in config and config["mode"] != full_config(name, {"rollouts": config.get("rollouts", 20)})["mode"]:
        out = {"mode": config["mode"], **out}
    return out
