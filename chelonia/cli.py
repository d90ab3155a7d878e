"""The chelonia command line (typer + rich). Every command has --json."""
from __future__ import annotations

import signal
import sqlite3
import sys
import textwrap
import threading
from pathlib import Path
from typing import Any, Optional

import typer
from rich import box
from rich.table import Column, Table

try:  # typer >= 0.20 carries its own copy of click
    from typer._click.exceptions import ClickException
except ImportError:
    from click.exceptions import ClickException

from chelonia import __version__
from chelonia.errors import Stopped, UserError
from chelonia.home import readable_home, writable_home
from chelonia.ledger import Ledger
from chelonia.output import console, err_console, error_line, print_json

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Design, fabricate and teach laminate crawling robots inspired by sea turtles.")
design_app = typer.Typer(no_args_is_help=True, help="Generate and inspect tagged designs.")
fin_app = typer.Typer(no_args_is_help=True, help="The fin library.")
hardware_app = typer.Typer(no_args_is_help=True, help="The real robot: servos and camera.")
policy_app = typer.Typer(no_args_is_help=True, help="Learned policies as files.")
app.add_typer(design_app, name="design")
app.add_typer(fin_app, name="fin")
app.add_typer(hardware_app, name="hardware")
app.add_typer(policy_app, name="policy")

STATE: dict[str, Any] = {"home": None}
JSON = typer.Option(False, "--json", help="machine-readable output")


def _print_version(wanted: bool) -> None:
    if wanted:
        console.print(f"chelonia {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _global(home: Optional[Path] = typer.Option(None, "--home", help="home folder (default $CHELONIA_HOME or ./outputs)"),
            version: bool = typer.Option(False, "--version", is_eager=True, callback=_print_version,
                                         help="print the version and exit")) -> None:
    STATE["home"] = home


def id_column(header: str, ids: list[str]) -> Column:
    """A table column that shows ids whole (they are what other commands take), whatever the width."""
    return Column(header, no_wrap=True, overflow="fold", min_width=max([len(header), *map(len, ids)]))


class WholeWordTable(Table):
    """A table that wraps text between words: each column but the last (free text, which may fold) is at
    least as wide as its longest word, where the terminal is wide enough for that."""

    def __rich_console__(self, console, options):
        before = [c.min_width for c in self.columns]
        for c in self.columns[:-1]:
            words = [w for cell in (c.header, *c.cells) if isinstance(cell, str) for w in cell.split()]
            c.min_width = max([c.min_width or 0, *map(len, words)])
        if self.__rich_measure__(console, options).minimum > options.max_width:
            for c, w in zip(self.columns, before):
                c.min_width = w
        yield from super().__rich_console__(console, options)


def compact_table(*columns: Column | str) -> Table:
    """A table for narrow terminals and pipes: light borders; text that does not fit wraps between
    words, never cut."""
    t = WholeWordTable(box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for c in columns:
        if isinstance(c, str):
            t.add_column(c, overflow="fold")
        else:
            t.columns.append(c)
    return t


def ledger() -> Ledger:
    return Ledger(writable_home(STATE["home"]))


def read_ledger() -> Ledger:
    """The ledger for a command that only reads: opened read-only when the home cannot be written."""
    home, writable = readable_home(STATE["home"])
    return Ledger(home, read_only=not writable)


# design ---------------------------------------------------------------------------------------------
@design_app.command("new")
def design_new(
    fin: Optional[str] = typer.Option(None, "--fin", help="caretta | natator | rectangle | ellipse | FILE (.dxf/.svg/.csv)"),
    base: Optional[Path] = typer.Option(None, "--from", help="a TOML design file to start from"),
    sets: list[str] = typer.Option([], "--set", help="section.name=value, repeatable (see `design params`)"),
    parent: Optional[str] = typer.Option(None, "--parent", help="tag of the design this one iterates on"),
    label: Optional[str] = typer.Option(None, "--label", help="a human label (not part of the tag)"),
    fin_root: Optional[str] = typer.Option(None, "--fin-root", help="X,Y of the traced fin's root point, "
                                                                    "in the file's own coordinates"),
    fin_tip: Optional[str] = typer.Option(None, "--fin-tip", help="X,Y of the traced fin's tip point, "
                                                                  "in the file's own coordinates"),
    force: bool = typer.Option(False, "--force", help="write the files even if a check fails"),
    stock: Optional[str] = typer.Option(None, "--stock", help="WxH in mm, e.g. 600x400: nest the parts on stock "
                                        "sheets of this size, as many as they need"),
    json_out: bool = JSON,
) -> None:
    """Generate cut files, horns and BUILD.md for a design; prints its tag and where the files are."""
    from chelonia.designs import build_design, new_design, parse_point, stock_sets

    d = build_design(base, sets + stock_sets(stock), fin, parent, label, parse_point(fin_root, "--fin-root"),
                     parse_point(fin_tip, "--fin-tip"))
    with ledger() as led:
        result = new_design(led, d, force=force)
    s = result.summary()
    if json_out:
        print_json(s)
        return
    console.print(f"design {s['tag']} ({d.fin.shape} fin) written to {s['folder']}")
    if result.lineage_kept:
        console.print(f"{s['tag']} was registered before: it keeps its label {s['label']!r} and parent "
                      f"{s['parent'] or '-'} (change them with `chelonia design label {s['tag']} --label ... "
                      f"--parent ...`)", highlight=False, markup=False, soft_wrap=True)
    if result.body_unchanged_from:
        console.print(f"body files identical to {result.body_unchanged_from}: only the fin sheet needs cutting")
    console.print(f"estimated mass {s['mass_g']:.0f} g; checks {'all passed' if s['checks_ok'] else 'FAILED (forced)'}")
    for p in (p for p in s["files"] if p == "BUILD.md" or p.endswith(("preview.svg", "outline.dxf", "coupon.stl"))):
        console.print(f"  {s['files'][p]}", highlight=False)


@design_app.command("label")
def design_label(tag: str = typer.Argument(..., help="design tag (or a unique prefix)"),
                 label: Optional[str] = typer.Option(None, "--label", help="the new label"),
                 parent: Optional[str] = typer.Option(None, "--parent", help='the new parent tag ("" clears it)'),
                 json_out: bool = JSON) -> None:
    """Change a design's label or parent: the only way to change them once a design is registered."""
    from chelonia.designs import set_lineage

    with ledger() as led:
        d = set_lineage(led, tag, label, parent)
    if json_out:
        print_json({"tag": d.tag, "label": d.label, "parent": d.parent})
        return
    console.print(f"design {d.tag}: label {d.label!r}, parent {d.parent or '-'}", highlight=False, markup=False,
                  soft_wrap=True)


@design_app.command("list")
def design_list(json_out: bool = JSON) -> None:
    """Every registered design."""
    with read_ledger() as led:
        rows = led.designs()
    if json_out:
        print_json([{"tag": r.tag, "label": r.label, "parent": r.parent, "fin": r.fin, "body_tag": r.body_tag,
                     "folder": r.folder, "created": r.created} for r in rows])
        return
    t = Table(id_column("tag", [r.tag for r in rows]), "fin", "label", id_column("parent", [r.parent or "" for r in rows]),
              id_column("body", [r.body_tag for r in rows]))
    for r in rows:
        t.add_row(r.tag, r.fin, r.label, r.parent or "", r.body_tag)
    console.print(t)


@design_app.command("show")
def design_show(tag: str, json_out: bool = JSON) -> None:
    """A design's parameters, files and checks."""
    import json

    with read_ledger() as led:
        row = led.design(tag)
        files = led.artifacts(row.tag)
    meta_path = Path(row.folder) / "design.json"
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):  # missing or damaged: the checks are unknown, not passed
        meta = None
    out = {"tag": row.tag, "label": row.label, "parent": row.parent, "body_tag": row.body_tag, "spec": row.spec,
           "folder": row.folder, "files": files, "checks": (meta or {}).get("checks"),
           "mass": (meta or {}).get("mass", {}), "fin": (meta or {}).get("fin", {})}
    if json_out:
        print_json(out)
        return
    console.print(f"{row.tag} {row.label}  parent {row.parent or '-'}  folder {row.folder}", highlight=False)
    t = Table("parameter", "value")
    for section, values in row.spec.items():
        for k, v in values.items():
            if isinstance(v, list) and len(v) > 6:
                v = f"[{len(v)} values]"
            t.add_row(f"{section}.{k}", str(v))
    console.print(t)
    if out["checks"] is None:
        console.print(f"{len(files)} files; checks: unknown ({meta_path} is missing or unreadable)", highlight=False)
        return
    failed = [c for group in out["checks"].values() for c in group if not c["ok"]]
    console.print(f"{len(files)} files; checks: {'all passed' if not failed else f'{len(failed)} FAILED'}")


@design_app.command("diff")
def design_diff(a: str, b: str, json_out: bool = JSON) -> None:
    """The parameters that differ between two designs."""
    from chelonia.designs import load_design

    with ledger() as led:
        da, db = load_design(led, a), load_design(led, b)
    rows = [{"parameter": k, "a": va, "b": vb} for k, va, vb in da.diff(db)]
    if json_out:
        print_json({"a": da.tag, "b": db.tag, "changed": rows})
        return
    t = Table("parameter", da.tag, db.tag, title=f"{len(rows)} changed parameter(s)")
    for r in rows:
        fmt = [f"[{len(v)} values]" if isinstance(v, list) and len(v) > 6 else str(v) for v in (r["a"], r["b"])]
        t.add_row(r["parameter"], *fmt)
    console.print(t)


@design_app.command("params")
def design_params(markdown: bool = typer.Option(False, "--markdown", help="as a markdown table"),
                  json_out: bool = JSON) -> None:
    """Every design parameter with its unit, default, range and help."""
    from chelonia.docs import parameter_rows, parameters_markdown

    if json_out:
        print_json(parameter_rows())
    elif markdown:
        sys.stdout.write(parameters_markdown())
    else:
        rows = parameter_rows()
        t = WholeWordTable(id_column("parameter", [r["parameter"] for r in rows]), "unit", "default", "range", "help",
                           box=box.SIMPLE_HEAD)
        for r in rows:
            t.add_row(r["parameter"], r["unit"], str(r["default"]), r["range"], r["help"])
        console.print(t)


# fins -----------------------------------------------------------------------------------------------
@fin_app.command("list")
def fin_list(width: float = typer.Option(130.0, "--body-width", help="body width the fins scale with (mm)"),
             json_out: bool = JSON) -> None:
    """The fin library with area, span, chord and aspect ratio."""
    from chelonia.design import CrawlerDesign
    from fins.library import LETTERS, LIBRARY, describe

    rows = []
    for name in LIBRARY:
        d = CrawlerDesign().with_updates({"body.width_mm": str(width), "fin.shape": name})
        rows.append({"fin": name, "letter": LETTERS[name], "description": describe(name),
                     **d.fin_outline().summary()})
    if json_out:
        print_json(rows)
        return
    t = Table("", "fin", "area cm²", "span mm", "chord mm", "aspect", "outline", title=f"body width {width:g} mm")
    for r in rows:
        t.add_row(r["letter"], r["fin"], f"{r['area_mm2'] / 100:.1f}", f"{r['span_mm']:.1f}", f"{r['chord_mm']:.1f}",
                  f"{r['aspect_ratio']:.2f}", r["description"][3:])
    console.print(t)


# learning ---------------------------------------------------------------------------------------------
ROBOT_FILE_OPT = typer.Option(None, "--robot", help="hardware: the robot file (default HOME/robot.toml, "
                                                    "written by `chelonia hardware check`)")
PORT_OPT = typer.Option(None, "--port", help="hardware: servo bus device, e.g. /dev/ttyUSB0")
CAMERA_OPT = typer.Option(None, "--camera", help="hardware: camera index, video/image file or stream URL")
RESET_OPT = typer.Option(None, "--reset", help="hardware: manual | manual:SECONDS | ur:ADDRESS")


def _connect_robot(home: Path, design, robot: Optional[Path], given: dict, stored: Optional[dict] = None):
    """The connected robot and the settings it uses, before anything is recorded."""
    from chelonia.robot import connect_robot, robot_values

    values = robot_values(home, robot, given, stored=stored, design=design)
    return connect_robot(design, values), values


@app.command("learn")
def learn_cmd(
    tag: Optional[str] = typer.Argument(None, help="design tag (or a unique prefix)"),
    env: str = typer.Option("sim:poppy", "--env", help="sim:poppy | sim:desert | hardware"),
    algo: str = typer.Option("groups", "--algo", help="groups | power | cma | random"),
    iterations: int = typer.Option(10, "--iterations"),
    rollouts: int = typer.Option(20, "--rollouts", help="rollouts per iteration (plus one of the mean policy)"),
    sessions: int = typer.Option(1, "--sessions", help="independent sessions, seeds seed .. seed+N-1"),
    seed: int = typer.Option(0, "--seed"),
    workers: int = typer.Option(1, "--workers", help="local worker processes"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:port)"),
    resume: Optional[str] = typer.Option(None, "--resume", help="continue an interrupted run"),
    mode: Optional[str] = typer.Option(None, "--mode", help="GrouPS mode: consistent | release"),
    robot: Optional[Path] = ROBOT_FILE_OPT,
    port: Optional[str] = PORT_OPT,
    camera: Optional[str] = CAMERA_OPT,
    reset: Optional[str] = RESET_OPT,
    algo_set: list[str] = typer.Option([], "--algo-set", help="learner option key=value, repeatable (e.g. latent=3, "
                                       "init_std=0.2, basis=harmonics, J=8); see README"),
    algo_config: Optional[Path] = typer.Option(None, "--algo-config", help="a TOML file of learner options "
                                               "(top-level keys; a \\[groups], \\[power], ... table for one algorithm)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="hardware: print the first trajectories and limits, move nothing"),
    json_out: bool = JSON,
) -> None:
    """Learn a gait for a tagged design; every rollout is committed to the ledger as it happens."""
    from chelonia.cluster import connect as connect_cluster
    from chelonia.designs import load_design
    from chelonia.loop import check_count, check_same_model, create_runs, learn, status_of, validate_runs
    from chelonia.progress import run_progress
    from chelonia.robot import cli_values

    options = {} if resume else _algo_options(algo, rollouts, algo_set, algo_config, mode)
    if env == "hardware" and dry_run and not resume:
        return _dry_run(tag, algo, rollouts, seed, options, json_out)
    check_count("--workers", workers)
    given = cli_values(port=port, camera=camera, reset=reset)
    home = writable_home(STATE["home"])
    robot_env = None
    with Ledger(home) as led:
        if resume:
            if algo_set or algo_config or mode:
                raise UserError("--resume continues with the run's own options; --algo-set, --algo-config and "
                                "--mode start new runs")
            row = led.run(resume)
            if row["status"] == "finished":
                raise UserError(f"run {row['id']} is already finished; start a new one with `chelonia learn {row['tag']}`")
            check_same_model(row, "resuming it")
            if status_of(row) == "running":
                held = row["lease"]
                raise UserError(f"run {row['id']} is running in process {held['pid']} on {held['host']}")
            run_ids = [row["id"]]
            if row["env"] == "hardware":
                robot_env, values = _connect_robot(home, load_design(led, row["tag"]), robot, given, row["options"])
                led.set_options(row["id"], values)
        else:
            if not tag:
                raise UserError("learn: name a design TAG (see `chelonia design list`) or --resume RUN")
            validate_runs(led, tag, env, algo, seed, sessions, iterations, rollouts, options)
            if scheduler:  # the cluster answers before a run is recorded
                scheduler = connect_cluster(scheduler)
            values = None
            if env == "hardware":
                if workers > 1 or scheduler:
                    raise UserError("--env hardware: one robot runs one trial at a time, here; "
                                    "drop --workers and --scheduler")
                robot_env, values = _connect_robot(home, load_design(led, tag), robot, given)
            try:
                run_ids = create_runs(led, tag, env, algo, seed, sessions, iterations, rollouts, options, env_options=values)
            except BaseException:
                if robot_env is not None:
                    robot_env.close()
                raise
    if not json_out:
        for rid in run_ids:
            err_console.print(f"run {rid}", highlight=False, soft_wrap=True)
    display = run_progress(home, run_ids, json_out)
    try:
        if display is not None:
            with display:
                results = learn(home, run_ids, workers, scheduler, tick=display.tick, env=robot_env)
        else:
            results = learn(home, run_ids, workers, scheduler, env=robot_env)
    except KeyboardInterrupt as e:
        err_console.print(f"{str(e) or 'interrupted'}; resume with: chelonia learn --resume {run_ids[0]}"
                          + (f" (and {len(run_ids) - 1} more, see `chelonia runs`)" if len(run_ids) > 1 else ""),
                          highlight=False)
        raise typer.Exit(getattr(e, "exit_code", 130))
    finally:
        if robot_env is not None:
            robot_env.close()
    if json_out:
        print_json({"runs": [{"id": r["id"], "seed": r["seed"], "status": r["status"], "mean_rewards": r["mean_rewards"]}
                             for r in results]})
        return
    t = compact_table(id_column("run", [r["id"] for r in results]), "seed", "status", "last mean cm", "best mean cm")
    for r in results:
        last = r["mean_rewards"][-1] if r["mean_rewards"] else None
        t.add_row(r["id"], str(r["seed"]), r["status"], f"{last:.2f}" if last is not None else "-",
                  f"{r['best_mean_reward']:.2f}" if r["best_mean_reward"] is not None else "-")
    console.print(t)


def _algo_options(algo: str, rollouts: int, sets: list[str], path: Optional[Path], mode: Optional[str]) -> dict[str, Any]:
    """The learner options of --algo-config FILE, then --algo-set key=value over them; each checked,
    a bad one named in a UserError."""
    from learning.algos import ALGORITHMS, full_config, load_config_file, parse_sets

    from chelonia.loop import check_count
    from learning.groups import MODES

    if algo not in ALGORITHMS:
        raise UserError(f"--algo {algo}: must be one of {', '.join(ALGORITHMS)}")
    check_count("--rollouts", rollouts)
    if mode is not None and mode not in MODES:
        raise UserError(f"--mode {mode}: must be one of {', '.join(MODES)}")
    try:
        from_file = load_config_file(path, algo) if path else {}
        full_config(algo, {"rollouts": rollouts, **from_file})
    except ValueError as e:
        raise UserError(f"--algo-config {path}: {e}" if path else f"--algo {algo}: {e}") from None
    try:
        from_sets = parse_sets(sets)
    except ValueError as e:
        raise UserError(f"--algo-set {e}") from None
    if mode is not None:
        if algo != "groups":
            raise UserError(f"--mode {mode}: a GrouPS option (--algo groups)")
        from_sets.setdefault("mode", mode)
    values = {**from_file, **from_sets}
    if "rollouts" in values:
        raise UserError("--algo-set rollouts: the population size is --rollouts")
    try:
        full_config(algo, {"rollouts": rollouts, **values})
    except ValueError as e:
        raise UserError(f"--algo-set: {e}") from None
    return values


def _dry_run(tag: Optional[str], algo: str, rollouts: int, seed: int, options: dict[str, Any], json_out: bool) -> None:
    """The first iteration's trajectories in raw servo units and the limits; nothing moves."""
    import numpy as np

    from chelonia.designs import load_design
    from hardware.profiles import profile
    from hardware.servo import JointMap
    from learning.algos import make_algorithm
    from learning.runner import policy_of
    from learning.sim.morphology import JOINTS

    if not tag:
        raise UserError("learn --dry-run: name a design TAG")
    with ledger() as led:
        d = load_design(led, tag)
    m = d.morphology()
    policy = policy_of(m, options)
    rng = np.random.default_rng(seed)
    algo_obj = make_algorithm(algo, policy, rng, {"rollouts": rollouts, **options})
    q = policy.trajectories(algo_obj.ask(rng, rollouts))
    jm = JointMap(profile(d.servo.profile))
    loop = np.concatenate([q, q[:, :1]], axis=1)
    raw = jm.to_raw(loop)
    limits = jm.raw_limits(np.asarray(m.limits_rad))
    if json_out:
        print_json({"design": d.tag, "profile": d.servo.profile, "joints": list(JOINTS),
                    "limits_raw": limits.tolist(), "trajectories_raw": raw.tolist()})
        return
    console.print(f"dry run of {d.tag} ({d.servo.profile}): raw limits {limits.tolist()}")
    for i, traj in enumerate(raw[:3]):
        console.print(f"trajectory {i}: " + " ".join("/".join(str(v) for v in step) for step in traj))
    console.print(f"... {len(raw)} trajectories of {raw.shape[1]} steps; nothing was moved")


@app.command("runs")
def runs_cmd(tag: Optional[str] = typer.Argument(None), json_out: bool = JSON) -> None:
    """Runs in the ledger with status (running, finished, interrupted) and progress."""
    from chelonia.loop import summary
    from learning.algos import changed_options

    with read_ledger() as led:
        wanted = led.design(tag).tag if tag else None
        rows = [{**summary(led, r["id"]), "config": r["config"]} for r in led.runs(wanted)]
    if json_out:
        print_json(rows)
        return
    # the id already names the design (its tag's first characters), the algorithm, environment and seed
    # (`chelonia runs --json` has each field)
    t = compact_table(id_column("run", [r["id"] for r in rows]), "status", "done", "best mean cm", "options")
    for r in rows:
        t.add_row(r["id"], r["status"], f"{r['iterations_done']}/{r['iterations']}",
                  f"{r['best_mean_reward']:.2f}" if r["best_mean_reward"] is not None else "-",
                  " ".join(f"{k}={v}" for k, v in changed_options(r["algo"], r["config"]).items()) or "defaults")
    console.print(t)


@app.command("codesign")
def codesign_cmd(
    tag: Optional[str] = typer.Argument(None, help="the design to start from (tag or unique prefix)"),
    env: list[str] = typer.Option([], "--env", help="simulated medium, repeatable (default sim:poppy)"),
    objective: str = typer.Option("mean", "--objective", help="over several --env: mean | worst"),
    budget: int = typer.Option(40, "--budget", help="candidates to propose"),
    algo: str = typer.Option("groups", "--algo", help="the inner learner: groups | power | cma | random"),
    iterations: int = typer.Option(10, "--iterations"),
    rollouts: int = typer.Option(20, "--rollouts", help="rollouts per iteration (plus one of the mean policy)"),
    sessions: int = typer.Option(3, "--sessions", help="sessions per candidate and medium, seeds seed .. seed+N-1"),
    seed: int = typer.Option(0, "--seed", help="seeds the optimiser and the sessions"),
    vary: list[str] = typer.Option([], "--vary", help="also search a number field, e.g. fin.span_ratio=0.6:1.0, "
                                   "or narrow a count, e.g. fin.scallops=0:4"),
    pareto: Optional[str] = typer.Option(None, "--pareto", help="secondary objectives of the Pareto front, some of "
                                         "mass,laser,torque"),
    workers: int = typer.Option(1, "--workers", help="local worker processes"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:port)"),
    resume: Optional[str] = typer.Option(None, "--resume", help="continue an interrupted study"),
    json_out: bool = JSON,
) -> None:
    """Co-design fin and gait: propose fins of the smooth family with their claws and scallops, learn each
    one's gait, keep the best."""
    from chelonia import fin_search, studies
    from chelonia.cluster import connect as connect_cluster
    from chelonia.loop import check_count
    from chelonia.output import interactive
    from chelonia.progress import run_progress
    from chelonia.study_report import markdown, score_text, study_json

    check_count("--workers", workers)
    home = writable_home(STATE["home"])
    if resume:
        if tag or env or vary or pareto is not None:
            raise UserError("--resume continues a study with its own settings; drop TAG, --env, --vary and --pareto")
        with Ledger(home) as led:
            study_id = studies.study(led, resume)["id"]
    elif not tag:
        raise UserError("codesign: name the design TAG to start from (see `chelonia design list`) or --resume STUDY")
    if scheduler:  # the cluster answers before a study is recorded; each candidate's runs connect again
        connect_cluster(scheduler).close()
    if not resume:
        study_id = fin_search.create_study(home, tag, env or ["sim:poppy"], algo, objective, budget, sessions,
                                           iterations, rollouts, seed, vary, pareto)
    shown = interactive(json_out)
    if shown:
        err_console.print(f"study {study_id}", highlight=False)

    def announce(c) -> None:
        if shown:
            err_console.print(f"candidate {c.n}: {c.tag or '-'} {score_text(c.score, c.stderr)}"
                              + (f" infeasible: {c.reason}" if c.reason else ""), highlight=False, soft_wrap=True)

    st = fin_search.Study(home, study_id, workers, display=lambda ids: run_progress(home, ids, json_out, "codesign"),
                          on_candidate=announce, scheduler=scheduler)
    try:
        cands = st.continue_()
    except KeyboardInterrupt as e:
        err_console.print(f"{str(e) or 'interrupted'}; resume with: chelonia codesign --resume {study_id}",
                          highlight=False)
        raise typer.Exit(getattr(e, "exit_code", 130))
    if json_out:
        print_json(study_json(st.row, cands))
    else:
        console.print(markdown(st.row, cands), highlight=False, markup=False)


@app.command("studies")
def studies_cmd(study: Optional[str] = typer.Argument(None, help="a study: its candidates"),
                out: Optional[Path] = typer.Option(None, "--out", help="with STUDY: learn fins A-D and the winner "
                                                   "on fresh seeds (once), then write the report into this folder"),
                workers: int = typer.Option(1, "--workers", help="with --out: local worker processes"),
                json_out: bool = JSON) -> None:
    """Co-design studies in the ledger, or one study's candidates."""
    from chelonia import studies
    from chelonia.loop import check_count
    from chelonia.progress import run_progress
    from chelonia.study_report import markdown, study_json, write_report

    check_count("--workers", workers)
    if out is not None:
        if not study:
            raise UserError("--out: name the STUDY to write")
        home = writable_home(STATE["home"])
        with Ledger(home) as led:
            study_id = studies.study(led, study)["id"]
        report = write_report(home, study_id, out, workers,
                              display=lambda ids: run_progress(home, ids, json_out, "report"))
        if json_out:
            print_json(report)
        else:
            with Ledger(home) as led:
                row, cands = studies.study(led, study_id), studies.candidates(led, study_id)
            console.print(markdown(row, cands, report["baseline"], report["fresh"]), highlight=False, markup=False)
            console.print(f"report: {out}", highlight=False)
        return
    with read_ledger() as led:
        rows = [studies.study(led, study)] if study else studies.studies(led)
        cands = {r["id"]: studies.candidates(led, r["id"]) for r in rows}
    shown = [study_json(r, cands[r["id"]]) for r in rows]
    if study:
        if json_out:
            print_json(shown[0])
        else:
            console.print(markdown(rows[0], cands[rows[0]["id"]]), highlight=False, markup=False)
        return
    if json_out:
        print_json([{k: s[k] for k in ("study", "spec", "done", "status", "best")} for s in shown])
        return
    t = compact_table(id_column("study", [s["study"] for s in shown]), "from", "media", "candidates", "status", "best cm")
    for s in shown:
        b = s["best"]
        t.add_row(s["study"], s["spec"]["tag"], " ".join(s["spec"]["envs"]), f"{s['done']}/{s['spec']['budget']}",
                  s["status"], f"{b['score']:.2f} ± {b['stderr']:.2f}" if b else "-")
    console.print(t)


@app.command("eval")
def eval_cmd(run: str, env: str = typer.Option(..., "--env", help="environment to execute the mean policies in"),
             repeats: int = typer.Option(1, "--repeats"), robot: Optional[Path] = ROBOT_FILE_OPT,
             port: Optional[str] = PORT_OPT, camera: Optional[str] = CAMERA_OPT, reset: Optional[str] = RESET_OPT,
             json_out: bool = JSON) -> None:
    """Execute each iteration's mean policy of RUN in ENV (the lab -> desert transfer) and store it."""
    from chelonia.designs import load_design
    from chelonia.loop import check_count, check_env, evaluate
    from chelonia.robot import cli_values

    check_env(env)
    check_count("--repeats", repeats)
    home = writable_home(STATE["home"])
    with Ledger(home) as led:
        row = led.run(run)
        if not led.iterations(row["id"]):
            raise UserError(f"run {row['id']} has no finished iteration to evaluate")
        robot_env, values = None, None
        if env == "hardware":
            robot_env, values = _connect_robot(home, load_design(led, row["tag"]), robot,
                                               cli_values(port=port, camera=camera, reset=reset))
        try:
            res = evaluate(led, row["id"], env, repeats, env_options=values, env=robot_env)
        except KeyboardInterrupt as e:
            err_console.print(f"{str(e) or 'interrupted'}; the results so far are kept (evaluation interrupted)",
                              highlight=False)
            raise typer.Exit(getattr(e, "exit_code", 130))
        finally:
            if robot_env is not None:
                robot_env.close()
    if json_out:
        print_json(res)
        return
    console.print(f"evaluation {res['eval']}", highlight=False, soft_wrap=True)
    t = Table("iteration", "learned (cm)", f"{env} (cm)")
    for row in res["iterations"]:
        vals = [v for v in row["rewards"] if v is not None]
        lab = row["lab_reward"]
        t.add_row(str(row["k"]), f"{lab:.2f}" if lab is not None else "-",
                  f"{sum(vals) / len(vals):.2f}" if vals else "invalid")
    console.print(t)
    for row in res["iterations"]:
        if row["invalid_reasons"]:
            why = "; ".join(dict.fromkeys(row["invalid_reasons"]))
            console.print(textwrap.shorten(f"iteration {row['k']}: {len(row['invalid_reasons'])} invalid: {why}",
                                           console.width, placeholder=" …"), highlight=False, soft_wrap=True)


@policy_app.command("export")
def policy_export(run: str, iteration: Optional[int] = typer.Option(None, "--iteration", help="iteration K (default: the last)"),
                  best: bool = typer.Option(False, "--best", help="the iteration whose mean policy scored best"),
                  out: Optional[Path] = typer.Option(None, "--out", help="FILE[.json]: writes FILE.json and FILE.csv "
                                                     "(default HOME/policies/RUN-kK)"),
                  json_out: bool = JSON) -> None:
    """A learned gait as JSON and CSV: joint targets per step in rad and in the servo's raw units."""
    from chelonia.policies import export_paths, policy_document, write_policy

    with ledger() as led:
        doc = policy_document(led, led.run(run)["id"], iteration, best)
        paths = export_paths(led.home, doc, out)
    write_policy(doc, paths)
    if json_out:
        print_json({"run": doc["run"], "iteration": doc["iteration"], "mean_reward": doc["mean_reward"],
                    "json": str(paths[0]), "csv": str(paths[1])})
        return
    reward = f"{doc['mean_reward']:.2f} cm" if doc["mean_reward"] is not None else "invalid"
    console.print(f"{doc['run']} iteration {doc['iteration']} (mean policy {reward} in {doc['env']}): "
                  f"{paths[0]} {paths[1]}", highlight=False)


@app.command("play")
def play_cmd(source: str = typer.Argument(..., help="a run id, or a policy file from `chelonia policy export`"),
             env: str = typer.Option(..., "--env", help="sim:poppy | sim:desert | hardware"),
             repeats: int = typer.Option(1, "--repeats"),
             iteration: Optional[int] = typer.Option(None, "--iteration", help="of a run: iteration K (default: the last)"),
             best: bool = typer.Option(False, "--best", help="of a run: the iteration whose mean policy scored best"),
             port: Optional[str] = typer.Option(None, "--port", help="hardware: servo bus device"),
             camera: Optional[str] = typer.Option(None, "--camera", help="hardware: camera index or video file"),
             reset: str = typer.Option("manual", "--reset", help="hardware: manual | manual:SECONDS | ur:ADDRESS"),
             json_out: bool = JSON) -> None:
    """Execute one policy N times in ENV; the trials are recorded in the ledger as an evaluation."""
    from chelonia.policies import play

    env_options = None
    if env == "hardware":
        env_options = {"reset": reset, **({"port": port} if port else {}), **({"camera": camera} if camera else {})}
    with ledger() as led:
        res = play(led, source, env, repeats, iteration, best, env_options)
    if json_out:
        print_json(res)
        return
    t = Table("repeat", f"{env} (cm)", title=f"{res['eval']}: {res['run']} iteration {res['iteration']}")
    for r, v in enumerate(res["rewards"]):
        t.add_row(str(r), f"{v:.4f}" if v is not None else "invalid")
    console.print(t)
    if res["recorded_reward"] is not None:
        console.print(f"recorded in {res['recorded_env']}: {res['recorded_reward']:.4f} cm", highlight=False)


@app.command("compare")
def compare_cmd(targets: list[str] = typer.Argument(..., help="design tags and/or run ids"),
                out: Optional[Path] = typer.Option(None, "--out", help="report path (default: HOME/reports/...)"),
                json_out: bool = JSON) -> None:
    """A self-contained HTML report comparing designs and their learning, and a summary here."""
    from chelonia.comparison import resolve
    from chelonia.report import default_out, group_rows, markdown, write_report

    home = writable_home(STATE["home"])
    with Ledger(home) as led:
        comparison = resolve(led, targets)
    paths = write_report(comparison, (out or default_out(home, targets)).resolve())
    if json_out:
        print_json({"report": str(paths["index.html"]), "files": {k: str(v) for k, v in paths.items()},
                    "groups": group_rows(comparison), "notes": comparison.notes})
        return
    sys.stdout.write(markdown(comparison))
    console.print(f"report: {paths['index.html']}", highlight=False)


@app.command("demo")
def demo_cmd(workers: int = typer.Option(2, "--workers"), json_out: bool = JSON) -> None:
    """The whole study in the simulator: four fins, lab learning, desert transfer, the report."""
    from chelonia.demo import run_demo
    from chelonia.progress import run_progress

    home = writable_home(STATE["home"])
    say = (lambda m: None) if json_out else (lambda m: err_console.print(m, highlight=False, markup=False))
    res = run_demo(home, workers=workers, say=say,
                   watch=lambda run_ids: run_progress(home, run_ids, json_out, title="demo"))
    if json_out:
        print_json(res)
        return
    sys.stdout.write(res["summary"])
    console.print(f"report: {res['report']}  ({res['timings']['total_s']:.0f} s)", highlight=False)


@hardware_app.command("check")
def hardware_check(robot: Optional[Path] = typer.Option(None, "--robot", help="robot file to start from and to write "
                                                                               "(default HOME/robot.toml)"),
                   port: Optional[str] = typer.Option(None, "--port", help="servo bus device"),
                   baud: Optional[int] = typer.Option(None, "--baud", help="bus baud rate (XL-320 factory: 1000000)"),
                   ids: Optional[str] = typer.Option(None, "--ids", help="servo IDs in joint order fin_left,fin_right,"
                                                                         "base_left,base_right (default 1,2,3,4)"),
                   camera: Optional[str] = typer.Option(None, "--camera", help="camera index, image/video file or "
                                                                               "stream URL"),
                   reset: Optional[str] = typer.Option(None, "--reset", help="manual | manual:SECONDS | ur:ADDRESS"),
                   reset_poses: Optional[str] = typer.Option(None, "--reset-poses", help="the UR arm's poses file"),
                   profile_name: Optional[str] = typer.Option(None, "--profile", help="servo profile (default xl320)"),
                   marker_dict: Optional[str] = typer.Option(None, "--marker-dict", help="ArUco dictionary, e.g. 4x4_50"),
                   marker: Optional[int] = typer.Option(None, "--marker", help="ArUco marker id on the robot"),
                   marker_cm: Optional[float] = typer.Option(None, "--marker-cm", help="printed marker side (cm)"),
                   forward: Optional[str] = typer.Option(None, "--forward", help="the robot's forward direction in "
                                                                                 "the image, X,Y (default 1,0)"),
                   floor: list[str] = typer.Option([], "--floor", help="PX_X,PX_Y=CM_X,CM_Y: an image point and where "
                                                                       "it lies on the floor; four of them"),
                   json_out: bool = JSON) -> None:
    """Ping the four servos, read limits, temperatures and voltages, find the marker in a frame, try the
    reset; if all is well, write the robot file that learning and evaluation then use. Exit 1 if not."""
    from chelonia.robot import ROBOT_FILE, cli_values, options_of, robot_values
    from hardware.check import check_robot
    from hardware.options import write_robot_file
    from hardware.robot import RobotUnavailable

    home = writable_home(STATE["home"])
    given = cli_values(port=port, baud=baud, ids=ids, camera=camera, reset=reset, reset_poses=reset_poses,
                       profile=profile_name, marker_dict=marker_dict, marker_id=marker, marker_cm=marker_cm,
                       forward=forward, floor=floor)
    options = options_of(robot_values(home, robot, given, new_file=True))
    try:
        report = check_robot(options)
    except RobotUnavailable as e:
        raise UserError(str(e)) from None
    target = robot or home / ROBOT_FILE
    if report["ok"]:
        write_robot_file(options, target, comment="written by `chelonia hardware check`, which verified it")
        report["robot_file"] = str(target)
    if json_out:
        print_json(report)
    else:
        t = Table("servo", "model", "limits", "temperature", "voltage", "status")
        for i, s in report["servos"].items():
            if "error" in s:
                t.add_row(i, "-", "-", "-", "-", s["error"])
            else:
                t.add_row(i, str(s["model"]), f"{s['limits_raw'][0]}..{s['limits_raw'][1]}", f"{s['temperature_c']} °C",
                          f"{s['voltage_v']:.1f} V", "ok" if not s["hardware_error"] else f"error {s['hardware_error']:#04x}")
        console.print(t)
        m = report["marker"]
        console.print(f"marker {options.marker_id} ({options.marker_dict}): "
                      + (f"found at {m['center_px']}" if m.get("found") else "NOT found"), highlight=False)
        for problem in report["problems"]:
            err_console.print(f"problem: {problem}", highlight=False)
        if report["ok"]:
            console.print(f"all checks passed; robot file written: {target}", highlight=False)
    if not report["ok"]:
        raise typer.Exit(1)


STOPPED_BY: list[int] = []  # the stop signal this process received, if any


def _stop_on_signal(signum: int, frame) -> None:
    STOPPED_BY.append(signum)
    raise Stopped(signum)


def _install_stop_signals() -> None:
    """SIGTERM and SIGHUP stop a command as Ctrl-C does (the run is recorded as interrupted, the robot
    goes limp); a signal that is ignored (SIGHUP under nohup) stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, _stop_on_signal)


def _not_utf8(args: list[str]) -> str | None:
    for a in args:
        try:
            a.encode("utf-8")
        except UnicodeEncodeError:
            return a.encode("utf-8", "backslashreplace").decode("utf-8")
    return None


def run(args: list[str]) -> int:
    """The command line on `args`: the exit code; every failure one line on stderr, never a traceback."""
    _install_stop_signals()
    try:
        bad = _not_utf8(args)
        if bad is not None:
            raise UserError(f"argument {bad!r} is not valid UTF-8 text")
        code = app(args=args, standalone_mode=False, prog_name="chelonia")
        if code == 130 and STOPPED_BY:  # typer turns every KeyboardInterrupt into 130
            return 128 + STOPPED_BY[-1]
        return code if isinstance(code, int) else 0
    except ClickException as e:
        if type(e).__name__ != "NoArgsIsHelpError":  # that one has printed the help already
            from chelonia.option_errors import unreadable_value_line

            error_line(unreadable_value_line(e, args) or e.format_message())
        return e.exit_code
    except UserError as e:
        error_line(e)
        return 2
    except Stopped as e:
        error_line(e)
        return e.exit_code
    except (KeyboardInterrupt, typer.Abort):
        error_line("interrupted")
        return 130
    except sqlite3.DatabaseError as e:
        error_line(f"ledger: {e}")
        return 2
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        error_line(f"{where}{e.strerror or e}")
        return 2


def main() -> None:
    code = run(sys.argv[1:])
    try:
        sys.stdout.flush()
    except OSError:  # a closed pipe (`chelonia runs | head`)
        pass
    sys.exit(code)


if __name__ == "__main__":
    main()
