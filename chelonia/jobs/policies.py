"""Learned policies as artifacts: export one iteration's mean policy of a run as JSON and CSV, and
play a policy (from a run or an exported file) in an environment, recorded as an evaluation.

The JSON document (format "chelonia-policy/1"):
    run, design (tag), env and algo of the run, iteration, mean_reward (the run's recorded reward of
    that iteration's mean policy), policy {basis, T, J}, joints, theta (D x J, rad), neutral_rad,
    limits_rad, servo_profile, targets_rad (T x D: one cycle of joint targets per step, neutral +
    theta phi_t, clipped to the limits) and targets_raw (the same in the servo profile's raw units).
The CSV holds the targets: a header, then one line per step: step, the joints in rad, the joints raw.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from chelonia.jobs.designs import load_design
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger
from chelonia.jobs.evaluations import record
from chelonia.jobs.loop import check_env
from chelonia.model.morphology import morphology_of
from hardware.profiles import profile
from hardware.servo import JointMap
from learning.algos import policy_options
from learning.runner import policy_of
from learning.protocol import JOINTS

FORMAT = "chelonia-policy/1"


def pick_iteration(ledger: Ledger, run_id: str, iteration: int | None, best: bool) -> dict[str, Any]:
    """The run's iteration K, the one whose mean policy scored best, or the last one."""
    its = ledger.iterations(run_id)
    if not its:
        raise UserError(f"run {run_id} has no finished iteration")
    if iteration is not None and best:
        raise UserError("--iteration and --best: choose one")
    if best:
        scored = [it for it in its if it["mean_reward"] is not None]
        if not scored:
            raise UserError(f"run {run_id}: no iteration has a valid mean-policy reward for --best")
        return max(scored, key=lambda it: it["mean_reward"])
    if iteration is None:
        return its[-1]
    found = [it for it in its if it["k"] == iteration]
    if not found:
        raise UserError(f"--iteration {iteration}: run {run_id} has iterations 0..{its[-1]['k']}")
    return found[0]


def policy_document(ledger: Ledger, run_id: str, iteration: int | None = None, best: bool = False) -> dict[str, Any]:
    row = ledger.run(run_id)
    it = pick_iteration(ledger, row["id"], iteration, best)
    design = load_design(ledger, row["tag"])
    m = morphology_of(design)
    options = policy_options(row["config"])
    theta = np.array(it["mean_theta"], dtype=float)
    q = policy_of(m, row["config"]).trajectories(theta[None])[0]
    raw = JointMap(profile(design.servo.profile)).to_raw(q)
    return {
        "format": FORMAT,
        "run": row["id"],
        "design": row["tag"],
        "env": row["env"],
        "algo": row["algo"],
        "iteration": it["k"],
        "mean_reward": it["mean_reward"],
        "policy": options,
        "joints": list(JOINTS),
        "theta": theta.tolist(),
        "neutral_rad": list(m.neutral_rad),
        "limits_rad": [list(lim) for lim in m.limits_rad],
        "servo_profile": design.servo.profile,
        "targets_rad": q.tolist(),
        "targets_raw": raw.tolist(),
    }


def policy_csv(doc: dict[str, Any]) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["step"] + [f"{j}_rad" for j in doc["joints"]] + [f"{j}_raw" for j in doc["joints"]])
    for t, (rad, raw) in enumerate(zip(doc["targets_rad"], doc["targets_raw"])):
        w.writerow([t] + [repr(float(v)) for v in rad] + [int(v) for v in raw])
    return out.getvalue()


def export_paths(home: Path, doc: dict[str, Any], out: Path | None) -> tuple[Path, Path]:
    if out is None:
        stem = Path(home) / "policies" / f"{doc['run']}-k{doc['iteration']}"
    else:
        stem = out.with_suffix("") if out.suffix in (".json", ".csv") else out
    return stem.with_suffix(".json"), stem.with_suffix(".csv")


def write_policy(doc: dict[str, Any], paths: tuple[Path, Path]) -> None:
    """Both files or neither: each is written beside its target and renamed into place."""
    texts = (json.dumps(doc, indent=1) + "\n", policy_csv(doc))
    temps = []
    try:
        for path, text in zip(paths, texts):
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
            temps.append(tmp)
            with os.fdopen(fd, "w") as f:
                f.write(text)
        for tmp, path in zip(temps, paths):
            os.replace(tmp, path)
    except OSError as e:
        for tmp in temps:
            Path(tmp).unlink(missing_ok=True)
        raise UserError(f"--out {paths[0].parent}: cannot write the policy files ({e.strerror or e})") from None


def load_policy(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as e:
        raise UserError(f"policy file {path}: cannot read it ({e.strerror or e})") from None
    except json.JSONDecodeError as e:
        raise UserError(f"policy file {path}: not JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise UserError(
            f"policy file {path}: format {doc.get('format') if isinstance(doc, dict) else None!r}, "
            f"expected {FORMAT!r} (written by `chelonia policy export`)"
        )
    q = np.asarray(doc.get("targets_rad"), dtype=float)
    if q.ndim != 2 or q.shape[1] != len(JOINTS) or not np.all(np.isfinite(q)):
        raise UserError(f"policy file {path}: targets_rad must be T x {len(JOINTS)} finite numbers (rad)")
    return doc


def policy_source(ledger: Ledger, source: str, iteration: int | None = None, best: bool = False) -> dict[str, Any]:
    """The policy document `play` executes: of a run (iteration K, the best or the last) or of a policy file."""
    if Path(source).suffix == ".json" or Path(source).is_file():
        if iteration is not None or best:
            raise UserError("--iteration / --best choose from a run; a policy file holds one policy")
        return load_policy(Path(source))
    return policy_document(ledger, ledger.run(source)["id"], iteration, best)


def play(
    ledger: Ledger,
    source: str,
    env_name: str,
    repeats: int = 1,
    iteration: int | None = None,
    best: bool = False,
    env_options: dict[str, Any] | None = None,
    env=None,
) -> dict[str, Any]:
    """Execute one policy `repeats` times in `env_name` and record the trials as an evaluation of
    its run (chelonia.jobs.evaluations.record, as `eval` does). `source`: a run id (its iteration K, best or last
    mean policy) or an exported file. `env`, if given, is the environment already built (the connected robot)."""
    check_env(env_name)
    if repeats < 1:
        raise UserError(f"--repeats = {repeats}: must be >= 1")
    doc = policy_source(ledger, source, iteration, best)
    run = ledger.run(doc["run"])
    options = dict(env_options or {})
    if env_name == "hardware" and env is None:
        options.setdefault("profile", load_design(ledger, doc["design"]).servo.profile)
    q = np.asarray(doc["targets_rad"], dtype=float)
    digest = hashlib.sha256(q.tobytes()).hexdigest()[:12]
    seed = int(hashlib.sha256(f"{digest}|{env_name}".encode()).hexdigest()[:15], 16)
    k = doc["iteration"]
    res = record(
        ledger,
        run,
        env_name,
        q[None],
        [k],
        repeats,
        seed,
        kind=f"play-k{k}",
        env_options=options or None,
        env=env,
        extra={"play": True, "targets_digest": digest},
    )
    return {
        "eval": res["eval"],
        "run": doc["run"],
        "iteration": k,
        "env": env_name,
        "repeats": repeats,
        "recorded_reward": doc["mean_reward"],
        "recorded_env": doc["env"],
        "rewards": res["rewards"][k],
        "invalid_reasons": res["invalid_reasons"][k],
    }
