"""Co-design of fin shape and gait: an outer optimiser proposes fins, GrouPS learns each one's gait.

The outer loop is Optuna's TPE sampler (a maintained library; TPE handles a mixed box of a dozen
numbers with a few tens of trials, where CMA-ES needs more trials than a 40-candidate budget gives
it, it takes the claws and scallops as integer dimensions as they are, and it treats infeasible
trials as failures without a penalty value). The search is over the score alone; the secondary
objectives are recorded with each candidate and their Pareto front drawn from the recorded ones
(chelonia.jobs.secondaries says why). Each candidate is a real
design: rendered, checked and tagged by `new_design`, parented on the best candidate before it
(the start design for the first); a design that cannot be made or fails a check is recorded with
the message and costs no learning. Its runs are ordinary ledger runs, sessions x environments, with
the study's seeds (the same seeds for every candidate).

Reproducible and resumable: the sampler is seeded; a study continues by replaying its recorded
candidates into a fresh sampler (ask, check the parameters are the recorded ones, tell the recorded
score), which leaves the sampler exactly where the uninterrupted study had it. A candidate is recorded
once, in one transaction, when its score is known; the runs of a candidate interrupted while learning
are found again by design, environment and seed and resumed.

The ledger is the study's record; the Optuna study is its mirror in an Optuna storage (an RDB URL,
by default `sqlite:///HOME/studies/optuna.sqlite`), named by the study id, so that `optuna.load_study`,
`trials_dataframe()` and optuna-dashboard see every candidate: trial n is candidate n, COMPLETE with its
score or FAIL when infeasible, its tag, standard error, reason and per-medium scores as user attributes.
Each time a study runs (new or resumed) its mirror is rebuilt from the ledger: deleted, created afresh
and filled by the replay, so a mirror left behind by a killed process (a trial still RUNNING) or
written by another version never steers the sampler.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import optuna
from optuna.distributions import BaseDistribution, FloatDistribution, IntDistribution
from optuna.trial import TrialState

from chelonia.store import studies
from chelonia.model.spec import SECTIONS, CrawlerDesign
from chelonia.model.validate import validate
from chelonia.jobs.designs import load_design, new_design
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger
from chelonia.store.owner import new_owner
from chelonia.jobs.loop import check_count, create_runs, learn, model_version, status_of, summary, validate_runs
from chelonia.model.params import Param, section_fields
from chelonia.jobs.secondaries import measure, parse_pareto
from chelonia.store.studies import Candidate
from fins import family

OBJECTIVES = ("mean", "worst")
BUDGET = (1, 10_000)
FAMILY_KEYS = tuple(f"fin.family.{name}" for name in family.NAMES)


@dataclass(frozen=True)
class Dimension:
    key: str  # fin.family.<name> or a design field section.name
    lo: float
    hi: float
    integer: bool = False  # a count (fin.claws, fin.scallops): the integers lo..hi


# the discrete choices every study searches, with their fields' whole range (a --vary narrows one)
DISCRETE = ("fin.claws", "fin.scallops")


def family_dimensions() -> list[Dimension]:
    return [Dimension(key, b.lo, b.hi) for key, b in zip(FAMILY_KEYS, family.BOX)]


def field_of(key: str) -> tuple[Param, Any]:
    """The declaration and default of the design field `section.name`."""
    section, _, name = key.partition(".")
    return {n: (meta, default) for n, meta, default in section_fields(SECTIONS[section])}[name]


def discrete_dimensions() -> list[Dimension]:
    return [Dimension(key, field_of(key)[0].lo, field_of(key)[0].hi, integer=True) for key in DISCRETE]


def parse_vary(item: str) -> Dimension:
    """`fin.span_ratio=0.6:1.0` (or a count, `fin.scallops=0:4`) as a dimension of the search; UserError
    naming what is wrong."""
    key, eq, rng = item.partition("=")
    key = key.strip()
    section, _, name = key.partition(".")
    fields = (
        {n: (meta, default) for n, meta, default in section_fields(SECTIONS[section])} if section in SECTIONS else {}
    )
    numbers = sorted(
        n for n, (_, default) in fields.items() if isinstance(default, (int, float)) and not isinstance(default, bool)
    )
    if not eq or section not in SECTIONS:
        raise UserError(
            f"--vary {item!r}: expected section.name=LO:HI with a number field of the design, "
            f"e.g. fin.span_ratio=0.6:1.0"
        )
    if name not in numbers:
        raise UserError(f"--vary {key}: not a number field of the design; {section} has {', '.join(numbers)}")
    meta, default = fields[name]
    integer = isinstance(default, int)
    lo_text, colon, hi_text = rng.partition(":")
    try:
        lo, hi = (int(lo_text), int(hi_text)) if integer else (float(lo_text), float(hi_text))
    except ValueError:
        lo = hi = math.nan
    if not colon or not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
        kind = "two integers" if integer else "two numbers"
        raise UserError(f"--vary {key}={rng}: expected LO:HI, {kind} with LO < HI, {meta.range_text()}")
    if not (meta.admits(lo) and meta.admits(hi)):
        unit = f" {meta.unit}" if meta.unit not in ("", "-") else ""
        raise UserError(f"--vary {key}={rng}: the range must lie {meta.range_text()}{unit}")
    return Dimension(key, lo, hi, integer)


def distributions(dims: list[Dimension]) -> dict[str, BaseDistribution]:
    return {d.key: IntDistribution(int(d.lo), int(d.hi)) if d.integer else FloatDistribution(d.lo, d.hi) for d in dims}


def candidate_design(start: CrawlerDesign, params: dict[str, float], parent: str, label: str) -> CrawlerDesign:
    """The start design with the fin family member and field values `params` (DesignError if inconsistent)."""
    fin_family = tuple(params[k] for k in FAMILY_KEYS)
    fields = {k: v for k, v in params.items() if k not in FAMILY_KEYS}
    d = start.with_updates({"fin.shape": "family", "fin.family": fin_family, "fin.outline": (), **fields})
    return validate(d.with_label(label, parent))


MIN_SE_SESSIONS = 3  # sessions from which a standard error is given: below, one or two values say nothing of it


def score_of(per_env: dict[str, list[float]], objective: str) -> tuple[float, float | None]:
    """(score, standard error): per medium the mean over sessions and its standard error (None below
    MIN_SE_SESSIONS sessions); over media the mean (errors combined in quadrature, None when one medium
    has none) or the worst medium's."""
    means = {e: float(np.mean(v)) for e, v in per_env.items()}
    errs = {
        e: float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) >= MIN_SE_SESSIONS else None
        for e, v in per_env.items()
    }
    if objective == "worst":
        worst = min(means, key=lambda e: (means[e], e))
        return means[worst], errs[worst]
    known = [e for e in errs.values() if e is not None]
    combined = math.sqrt(sum(e * e for e in known)) / len(errs) if len(known) == len(errs) else None
    return float(np.mean(list(means.values()))), combined


# the study's settings ------------------------------------------------------------------------------
def study_spec(
    ledger: Ledger,
    tag: str,
    envs: list[str],
    algo: str,
    objective: str,
    budget: int,
    sessions: int,
    iterations: int,
    rollouts: int,
    seed: int,
    vary: list[str],
    pareto: str | None = None,
) -> dict[str, Any]:
    """The settings of a new study, every one checked (UserError before anything is written)."""
    lo, hi = BUDGET
    if isinstance(budget, bool) or not isinstance(budget, int) or not lo <= budget <= hi:
        raise UserError(f"--budget = {budget}: must be an integer in [{lo}, {hi}]")
    if objective not in OBJECTIVES:
        raise UserError(f"--objective {objective}: must be one of {', '.join(OBJECTIVES)}")
    if not envs:
        raise UserError("--env: name at least one simulated medium, e.g. --env sim:poppy")
    if len(set(envs)) != len(envs):
        raise UserError(f"--env: {', '.join(envs)} names a medium twice")
    for env in envs:
        tag, cfg = validate_runs(ledger, tag, env, algo, seed, sessions, iterations, rollouts)
        if not env.startswith("sim:"):
            raise UserError(f"--env {env}: co-design learns in the simulator; use a sim: medium")
    dims = [parse_vary(v) for v in vary]
    keys = [d.key for d in dims]
    if len(set(keys)) != len(keys) or any(k.startswith("fin.family") for k in keys):
        raise UserError(f"--vary {', '.join(keys)}: each field once; fin.family is searched already")
    narrowed = {d.key: d for d in dims if d.key in DISCRETE}
    discrete = [narrowed.get(d.key, d) for d in discrete_dimensions()]
    return {
        "tag": tag,
        "envs": envs,
        "algo": algo,
        "config": cfg,
        "objective": objective,
        "budget": budget,
        "sessions": sessions,
        "iterations": iterations,
        "rollouts": rollouts,
        "seed": seed,
        "discrete": [[d.key, d.lo, d.hi] for d in discrete],
        "vary": [[d.key, d.lo, d.hi] for d in dims if d.key not in DISCRETE],
        "pareto": parse_pareto(pareto),
        "startup_trials": startup_trials(budget),
        "optuna": optuna.__version__,
    }


def startup_trials(budget: int) -> int:
    """Candidates drawn at random before TPE models the scores: a quarter of the budget, at most
    Optuna's default of 10."""
    return max(1, min(10, budget // 4))


STORAGE_FILE = Path("studies") / "optuna.sqlite"


def default_storage(home: Path) -> str:
    """The Optuna storage of the home's studies: a SQLite file in its studies folder."""
    return f"sqlite:///{(Path(home) / STORAGE_FILE).resolve()}"


def open_storage(url: str | None, home: Path) -> optuna.storages.BaseStorage:
    """The Optuna storage at `url` (default_storage(home) when None); UserError naming --storage if it cannot
    be opened."""
    url = url or default_storage(home)
    if url == default_storage(home):
        (Path(home) / STORAGE_FILE).parent.mkdir(parents=True, exist_ok=True)
    try:
        return optuna.storages.RDBStorage(
            url, engine_kwargs={"connect_args": {"timeout": 30}} if url.startswith("sqlite") else None
        )
    except Exception as e:  # SQLAlchemy raises its own errors for a bad URL, a missing driver, a refused server
        reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UserError(
            f"--storage {url}: not an Optuna storage that opens ({reason}); e.g. sqlite:///study.db"
        ) from None


def study_id_for(spec: dict[str, Any]) -> str:
    salt = json.dumps(spec, sort_keys=True) + str(time.time_ns())
    return f"cd-{spec['tag'][:6]}-{hashlib.sha256(salt.encode()).hexdigest()[:6]}"


def dimensions(spec: dict[str, Any]) -> list[Dimension]:
    """The study's search box: the family, the discrete choices (none in a study recorded before they
    were searched) and the --vary fields, in that order (the order replay asks them in)."""
    return (
        family_dimensions()
        + [Dimension(k, lo, hi, integer=True) for k, lo, hi in spec.get("discrete", [])]
        + [Dimension(k, lo, hi, isinstance(field_of(k)[1], int)) for k, lo, hi in spec["vary"]]
    )


# the outer loop ------------------------------------------------------------------------------------
class Study:
    """One co-design study on a home folder: `continue_()` replays what is recorded, then proposes,
    makes, learns and scores candidates until the budget is spent."""

    def __init__(
        self,
        home: Path,
        study_id: str,
        workers: int = 1,
        display: Callable[[list[str]], Any] | None = None,
        on_candidate: Callable[[Candidate], None] | None = None,
        scheduler: str | None = None,
        storage: str | None = None,
    ):
        check_count("--workers", workers)
        self.home = Path(home)
        self.owner = new_owner()  # holds the runs this study creates, from their creation until they are learned
        self.id = study_id
        self.workers = workers
        self.scheduler = scheduler  # a Dask scheduler's address: each candidate's runs learn on its cluster
        self.display = display  # a candidate's runs -> a progress display (context manager with tick()) or None
        self.on_candidate = on_candidate
        with Ledger(self.home) as led:
            self.row = studies.study(led, study_id)
        self.spec = self.row["spec"]
        self.dists = distributions(dimensions(self.spec))
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.storage_url = storage or default_storage(self.home)
        self.storage = open_storage(storage, self.home)

    def _mirror(self) -> optuna.Study:
        """The study's Optuna mirror, rebuilt empty (see the module's docstring): `continue_` replays the
        ledger's candidates into it before it proposes new ones."""
        try:
            optuna.delete_study(study_name=self.id, storage=self.storage)
        except KeyError:
            pass
        mirror = optuna.create_study(
            study_name=self.id,
            storage=self.storage,
            direction="maximize",
            sampler=optuna.samplers.TPESampler(n_startup_trials=self.spec["startup_trials"], seed=self.spec["seed"]),
        )
        mirror.set_user_attr("chelonia_spec", self.spec)
        mirror.set_user_attr("ledger", str((self.home / "chelonia.sqlite").resolve()))
        start = self._start_params()
        if start is not None:
            mirror.enqueue_trial(start)
        return mirror

    def _start_params(self) -> dict[str, float] | None:
        """The start design's own fin as the first candidate, when it is a family member inside the box."""
        with Ledger(self.home) as led:
            d = load_design(led, self.spec["tag"])
        if d.fin.shape != "family":
            return None
        params = dict(zip(FAMILY_KEYS, d.fin.family))
        for key, lo, hi in self.spec.get("discrete", []) + self.spec["vary"]:
            section, _, name = key.partition(".")
            value = getattr(getattr(d, section), name)
            if not lo <= value <= hi:
                return None
            params[key] = value
        return params

    def continue_(self) -> list[Candidate]:
        self.optuna = self._mirror()
        with Ledger(self.home) as led:
            done = studies.candidates(led, self.id)
        for c in done:
            self._replay(c)
        while len(done) < self.spec["budget"]:
            trial = self.optuna.ask(self.dists)
            c = self._evaluate(len(done), trial.params, done)
            self._tell(trial, c)
            done.append(c)
            if self.on_candidate is not None:
                self.on_candidate(c)
        return done

    def _replay(self, c: Candidate) -> None:
        trial = self.optuna.ask(self.dists)
        if trial.params != c.params:
            raise UserError(
                f"study {self.id}: candidate {c.n} does not replay (recorded with optuna "
                f"{self.spec.get('optuna')}, this is {optuna.__version__}); start a new study"
            )
        self._tell(trial, c)

    def _tell(self, trial: optuna.Trial, c: Candidate) -> None:
        for key, value in (
            ("candidate", c.n),
            ("tag", c.tag),
            ("parent", c.parent),
            ("stderr", c.stderr),
            ("reason", c.reason),
            ("runs", list(c.runs)),
            ("scores", {env: list(v) for env, v in c.scores.items()}),
            ("secondary", dict(c.secondary)),
        ):
            trial.set_user_attr(key, value)
        if c.feasible:
            self.optuna.tell(trial, c.score)
        else:
            self.optuna.tell(trial, state=TrialState.FAIL)

    def _parent(self, done: list[Candidate]) -> str:
        scored = [c for c in done if c.feasible]
        return max(scored, key=lambda c: (c.score, -c.n)).tag if scored else self.spec["tag"]

    def _evaluate(self, n: int, params: dict[str, float], done: list[Candidate]) -> Candidate:
        parent = self._parent(done)
        with Ledger(self.home) as led:
            try:
                d = candidate_design(load_design(led, self.spec["tag"]), params, parent, f"{self.id} #{n}")
                made = new_design(led, d)
                tag, parent = made.design.tag, made.design.parent  # one registered before keeps its lineage
            except UserError as e:
                c = Candidate(n, params, None, parent, None, None, str(e), [], {})
                studies.add_candidate(led, self.id, c)
                return c
            run_ids = self.runs_of(led, tag, done)
        per_env, invalid = self.learn_and_score(run_ids)
        with Ledger(self.home) as led:
            secondary = measure(made.rendered.mass["total_g"], made.rendered.cut_time_s, led, run_ids)
            if invalid:
                c = Candidate(
                    n,
                    params,
                    tag,
                    parent,
                    None,
                    None,
                    f"the final mean policy made no valid trial in run {', '.join(invalid)}",
                    run_ids,
                    per_env,
                    secondary,
                )
            else:
                score, err = score_of(per_env, self.spec["objective"])
                c = Candidate(n, params, tag, parent, score, err, None, run_ids, per_env, secondary)
            studies.add_candidate(led, self.id, c)
        return c

    def learn_and_score(self, run_ids: list[str]) -> tuple[dict[str, list[float]], list[str]]:
        """Learn the runs not finished yet; the final mean-policy reward of each run by environment, and
        the runs whose final mean policy made no valid trial."""
        todo = [rid for rid in run_ids if self._unfinished(rid)]
        if todo:
            shown = self.display(todo) if self.display else None
            if shown is None:
                learn(self.home, todo, self.workers, self.scheduler, owner=self.owner)
            else:
                with shown:
                    learn(self.home, todo, self.workers, self.scheduler, tick=shown.tick, owner=self.owner)
        per_env: dict[str, list[float]] = {}
        invalid = []
        with Ledger(self.home) as led:
            for rid in run_ids:
                s = summary(led, rid)
                final = s["mean_rewards"][-1]
                if final is None:
                    invalid.append(rid)
                else:
                    per_env.setdefault(s["env"], []).append(final)
        return per_env, invalid

    def _unfinished(self, rid: str) -> bool:
        with Ledger(self.home) as led:
            return status_of(led.run(rid)) != "finished"

    def runs_of(self, led: Ledger, tag: str, done: list[Candidate], seeds: range | None = None) -> list[str]:
        """The candidate's runs, sessions per environment (the study's seeds, or `seeds`): those an
        interrupted attempt created (this study's, not yet claimed by a recorded candidate), then new ones."""
        sp = self.spec
        seeds = seeds if seeds is not None else search_seeds(sp)
        claimed = {rid for c in done for rid in c.runs}
        mine = [
            r
            for r in led.runs(tag)
            if r["created"] >= self.row["created"]
            and r["id"] not in claimed
            and r["algo"] == sp["algo"]
            and r["config"] == sp["config"]
            and r["iterations"] == sp["iterations"]
            and r["rollouts"] == sp["rollouts"]
            and r.get("sim_version") == model_version(r["env"])
        ]
        ids = []
        for env in sp["envs"]:
            for seed in seeds:
                found = [r["id"] for r in mine if r["env"] == env and r["seed"] == seed]
                ids += found[:1] or create_runs(
                    led, tag, env, sp["algo"], seed, 1, sp["iterations"], sp["rollouts"], sp["config"], owner=self.owner
                )
        return ids


def search_seeds(spec: dict[str, Any]) -> range:
    """The session seeds every candidate learns with."""
    return range(spec["seed"], spec["seed"] + spec["sessions"])


def create_study(
    home: Path,
    tag: str,
    envs: list[str],
    algo: str,
    objective: str,
    budget: int,
    sessions: int,
    iterations: int,
    rollouts: int,
    seed: int,
    vary: list[str],
    pareto: str | None = None,
) -> str:
    """Check the settings and record a new study; its id."""
    with Ledger(home) as led:
        spec = study_spec(led, tag, envs, algo, objective, budget, sessions, iterations, rollouts, seed, vary, pareto)
        study_id = study_id_for(spec)
        studies.add_study(led, study_id, spec)
    return study_id


def best(cands: list[Candidate]) -> Candidate | None:
    scored = [c for c in cands if c.feasible]
    return max(scored, key=lambda c: (c.score, -c.n)) if scored else None
