"""Homes that travel and ledgers that change only when asked: a copied home whose original is gone
reads and learns on its own files; a missing file is named; --home is checked (and taken after the
subcommand); a real schema-1 ledger is read by read-only commands without a byte of its schema changing,
migrated by a writing command after saying so (a copy kept) or by `chelonia migrate`; a writer that has
to wait names the process it waits for."""
import hashlib
import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from chelonia.store.ledger import SCHEMA
from tests.conftest import ROOT, run_cli, wait_until

TINY = ["--iterations", "2", "--rollouts", "4"]

# the ledger's first schema, as chelonia wrote it at a8949a2 (chelonia/ledger.py, SCHEMA = 1)
SCHEMA_1 = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS designs (
    tag TEXT PRIMARY KEY, body_tag TEXT NOT NULL, label TEXT NOT NULL, parent TEXT,
    spec TEXT NOT NULL, fin TEXT NOT NULL, folder TEXT NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS artifacts (
    tag TEXT NOT NULL, path TEXT NOT NULL, sha256 TEXT NOT NULL, PRIMARY KEY (tag, path));
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY, tag TEXT NOT NULL, env TEXT NOT NULL, algo TEXT NOT NULL, config TEXT NOT NULL,
    seed INTEGER NOT NULL, status TEXT NOT NULL, iterations INTEGER NOT NULL, rollouts INTEGER NOT NULL,
    pid INTEGER, host TEXT, created REAL NOT NULL, updated REAL NOT NULL);
CREATE TABLE IF NOT EXISTS iterations (
    run TEXT NOT NULL, k INTEGER NOT NULL, mean_theta TEXT NOT NULL, mean_reward REAL,
    mean_valid INTEGER NOT NULL, best_reward REAL, state TEXT NOT NULL, rng TEXT NOT NULL,
    created REAL NOT NULL, PRIMARY KEY (run, k));
CREATE TABLE IF NOT EXISTS rollouts (
    run TEXT NOT NULL, k INTEGER NOT NULL, n INTEGER NOT NULL, attempt INTEGER NOT NULL, kind TEXT NOT NULL,
    theta TEXT NOT NULL, q_digest TEXT NOT NULL, reward REAL, valid INTEGER NOT NULL, reason TEXT, info TEXT,
    created REAL NOT NULL, PRIMARY KEY (run, k, n, attempt));
CREATE TABLE IF NOT EXISTS evaluations (
    id TEXT PRIMARY KEY, run TEXT NOT NULL, env TEXT NOT NULL, repeats INTEGER NOT NULL,
    status TEXT NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS eval_results (
    eval TEXT NOT NULL, k INTEGER NOT NULL, r INTEGER NOT NULL, reward REAL, valid INTEGER NOT NULL,
    reason TEXT, info TEXT, PRIMARY KEY (eval, k, r));
CREATE INDEX IF NOT EXISTS runs_tag ON runs (tag);
"""


def one_line(out, code=2):
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == code and len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    return lines[0]


@pytest.fixture(scope="module")
def learned_home(design_home, tmp_path_factory):
    """A home with the default design and one finished run, made by the command line once."""
    home = tmp_path_factory.mktemp("learned") / "home"
    shutil.copytree(design_home[0], home)
    run_cli("learn", design_home[1], *TINY, home=home, check=True)
    return home, design_home[1]


def schema_1_home(learned_home, where: Path) -> Path:
    """A home whose ledger has schema 1, made with that schema's DDL from the rows of a real one; its
    design folder recorded as the absolute path of a home elsewhere (as schema 1 did)."""
    src, tag = learned_home
    home = where / "old-home"
    shutil.copytree(src / "designs", home / "designs")
    new = sqlite3.connect(src / "chelonia.sqlite")
    old = sqlite3.connect(home / "chelonia.sqlite")
    old.execute("PRAGMA journal_mode = WAL")
    old.executescript(SCHEMA_1)
    old.execute("INSERT OR IGNORE INTO meta VALUES ('schema', '1')")
    for table in ("designs", "artifacts", "runs", "iterations", "rollouts", "evaluations", "eval_results"):
        cols = [r[1] for r in old.execute(f"PRAGMA table_info({table})")]
        for row in new.execute(f"SELECT {', '.join(cols)} FROM {table}"):
            old.execute(f"INSERT INTO {table} VALUES ({', '.join('?' * len(cols))})", row)
    old.execute("UPDATE designs SET folder = ?", (f"/elsewhere/lab-home/designs/{tag}",))
    old.commit()
    old.close()
    new.close()
    return home


def schema_snapshot(path: Path):
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        return (db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()[0],
                db.execute("PRAGMA user_version").fetchone()[0],
                db.execute("SELECT type, name, sql FROM sqlite_master ORDER BY name").fetchall(),
                db.execute("SELECT folder FROM designs").fetchall())
    finally:
        db.close()


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_read_only_commands_leave_an_old_ledger_as_it_is(learned_home, tmp_path):
    home = schema_1_home(learned_home, tmp_path)
    tag = learned_home[1]
    before, file_before = schema_snapshot(home / "chelonia.sqlite"), digest(home / "chelonia.sqlite")
    assert before[:2] == ("1", 0) and "leases" not in {r[1] for r in before[2]}
    runs = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    assert [r["status"] for r in runs] == ["finished"] and runs[0]["iterations_done"] == 2
    plain = run_cli("runs", home=home, check=True)
    assert runs[0]["id"] in plain.stdout and plain.stderr == ""
    assert json.loads(run_cli("design", "list", "--json", home=home, check=True).stdout)[0]["tag"] == tag
    shown = json.loads(run_cli("design", "show", tag, "--json", home=home, check=True).stdout)
    assert Path(shown["folder"]) == (home / "designs" / tag).resolve() and shown["checks"]  # this home's files
    out = tmp_path / "report"
    cmp = json.loads(run_cli("compare", runs[0]["id"], "--out", str(out / "index.html"), "--json", home=home,
                             check=True).stdout)
    assert cmp["groups"][0]["runs"] == [runs[0]["id"]]
    assert json.loads(run_cli("studies", "--json", home=home, check=True).stdout) == []
    assert schema_snapshot(home / "chelonia.sqlite") == before  # schema 1, user_version 0, the same tables
    assert digest(home / "chelonia.sqlite") == file_before  # not a byte written
    assert not list(home.glob("chelonia.sqlite.schema-*"))


def test_a_writing_command_says_it_migrates_and_keeps_a_copy(learned_home, tmp_path):
    home = schema_1_home(learned_home, tmp_path)
    tag = learned_home[1]
    before = schema_snapshot(home / "chelonia.sqlite")
    out = run_cli("design", "label", tag, "--label", "moved", home=home, check=True)
    assert f"migrating schema 1 -> {SCHEMA}" in out.stderr and "chelonia.sqlite.schema-1.bak" in out.stderr
    backup = home / "chelonia.sqlite.schema-1.bak"
    assert schema_snapshot(backup) == before  # the old ledger, whole
    schema, version, tables, folders = schema_snapshot(home / "chelonia.sqlite")
    assert (schema, version) == (str(SCHEMA), SCHEMA) and {"leases", "studies"} <= {t[1] for t in tables}
    assert folders == [(f"designs/{tag}",)]  # relative to the home since schema 6
    again = run_cli("learn", tag, *TINY, home=home, check=True)
    assert "migrating" not in again.stderr  # once
    assert len(json.loads(run_cli("runs", "--json", home=home, check=True).stdout)) == 2


def test_chelonia_migrate_does_it_when_asked(learned_home, tmp_path):
    home = schema_1_home(learned_home, tmp_path)
    out = json.loads(run_cli("migrate", "--json", home=home, check=True).stdout)
    assert (out["from"], out["to"]) == (1, SCHEMA) and Path(out["backup"]).is_file()
    assert schema_snapshot(home / "chelonia.sqlite")[:2] == (str(SCHEMA), SCHEMA)
    assert "already at schema" in run_cli("migrate", home=home, check=True).stdout
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no ledger there" in one_line(run_cli("migrate", home=empty))


def test_a_copied_home_reads_and_learns_on_its_own_files(learned_home, tmp_path):
    original, tag = tmp_path / "lab", learned_home[1]
    shutil.copytree(learned_home[0], original)
    copy = tmp_path / "copy"
    subprocess.run(["cp", "-a", str(original), str(copy)], check=True)
    shutil.rmtree(original)
    shown = json.loads(run_cli("design", "show", tag, "--json", home=copy, check=True).stdout)
    assert Path(shown["folder"]) == (copy / "designs" / tag).resolve() and shown["checks"]
    learned = json.loads(run_cli("learn", tag, *TINY, "--seed", "1", "--json", home=copy, check=True).stdout)
    assert learned["runs"][0]["status"] == "finished"
    (copy / "designs" / tag / "design.json").unlink()
    line = one_line(run_cli("design", "show", tag, home=copy))
    assert f"{copy / 'designs' / tag / 'design.json'} is missing" in line or "design.json is missing" in line, line
    shutil.rmtree(copy / "designs" / tag)
    assert "is missing" in one_line(run_cli("design", "show", tag, home=copy))


def test_home_must_have_a_parent_and_is_taken_after_the_subcommand(tmp_path, learned_home):
    typo = tmp_path / "no-such-folder" / "home"
    for args in (["runs"], ["design", "new"], ["design", "list", "--json"]):
        line = one_line(run_cli("--home", str(typo), *args, home=tmp_path / "unused"))
        assert line.startswith(f"error: --home {typo}: its parent folder {typo.parent} does not exist"), line
    assert not typo.parent.exists() and not (tmp_path / "unused").exists()
    env_line = one_line(run_cli("runs", home=typo))
    assert env_line.startswith(f"error: CHELONIA_HOME {typo}:"), env_line
    made = run_cli("design", "list", "--json", "--home", str(typo), "--init", home=tmp_path / "unused")
    assert made.returncode == 0 and json.loads(made.stdout) == [] and not typo.exists()  # read-only: nothing made
    run_cli("fin", "list", home=tmp_path)  # any command works with a good home
    home = learned_home[0]
    after = run_cli("runs", "--json", "--home", str(home), home=tmp_path / "unused", check=True)
    assert len(json.loads(after.stdout)) >= 1
    eq = run_cli("runs", f"--home={home}", "--json", home=tmp_path / "unused", check=True)
    assert json.loads(eq.stdout) == json.loads(after.stdout)
    new = tmp_path / "a" / "b" / "home"
    run_cli("design", "new", "--fin", "ellipse", "--home", str(new), "--init", home=tmp_path / "unused", check=True)
    assert (new / "chelonia.sqlite").is_file()


def test_a_waiting_writer_names_the_process_that_holds_the_ledger(learned_home, tmp_path):
    home = tmp_path / "home"
    shutil.copytree(learned_home[0], home)
    holder_code = ("import sys, time\nfrom chelonia.store.ledger import Ledger\n"
                   "led = Ledger(sys.argv[1])\nled.transaction().__enter__()\nprint('held', flush=True)\n"
                   "time.sleep(120)\n")
    holder = subprocess.Popen([sys.executable, "-c", holder_code, str(home), "--holding-the-ledger"], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True)
    err_path = tmp_path / "writer.err"
    try:
        assert holder.stdout.readline().strip() == "held"
        os.kill(holder.pid, signal.SIGSTOP)  # stopped mid-transaction
        with open(err_path, "w") as err:
            writer = subprocess.Popen([sys.executable, "-m", "chelonia", "design", "label", learned_home[1],
                                       "--label", "x"], cwd=ROOT, env={**os.environ, "CHELONIA_HOME": str(home)},
                                      stdout=subprocess.DEVNULL, stderr=err, text=True)
        assert wait_until(lambda: "held by process" in err_path.read_text(), 60, 0.1), err_path.read_text()
        assert writer.poll() is None  # waiting, not failing
        notice = err_path.read_text()
        assert f"held by process {holder.pid}" in notice and "--holding-the-ledger" in notice
        assert f"kill -CONT {holder.pid}" in notice and "disk" not in notice
        os.kill(holder.pid, signal.SIGKILL)  # the kernel drops its lock; the writer goes on
        assert writer.wait(timeout=60) == 0, err_path.read_text()
    finally:
        for p in (holder,):
            if p.poll() is None:
                p.kill()
        holder.wait()
    assert json.loads(run_cli("design", "show", learned_home[1], "--json", home=home, check=True).stdout)["label"] == "x"


def test_the_ledger_keeps_relative_folders_and_reads_old_absolute_ones_in_this_home(tmp_path):
    from chelonia.store.ledger import Ledger

    with Ledger(tmp_path / "h") as led:
        led.add_design("abcdef123456", "b", "l", None, {}, "caretta", str(tmp_path / "h" / "designs" / "abcdef123456"),
                       {})
        assert led.db.execute("SELECT folder FROM designs").fetchone()[0] == "designs/abcdef123456"
        assert led.design("abcdef123456").folder == str((tmp_path / "h" / "designs" / "abcdef123456").resolve())
        led.db.execute("UPDATE designs SET folder='/gone/home/designs/abcdef123456'")
        assert led.design("abcdef123456").folder == str((tmp_path / "h" / "designs" / "abcdef123456").resolve())
        led.db.execute("UPDATE designs SET folder='/some/where/else'")
        assert led.design("abcdef123456").folder == "/some/where/else"
