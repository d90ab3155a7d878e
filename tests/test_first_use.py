"""What a new user meets on the command line: run ids shown whole and taken by any unique prefix,
progress on a terminal only, lineage kept unless changed with `design label`."""
import json
import os
import pty
import select
import sys

from tests.conftest import ROOT, run_cli

TINY = ["--iterations", "2", "--rollouts", "4"]


def new_design(home, *args):
    return json.loads(run_cli("design", "new", "--json", *args, home=home, check=True).stdout)


def test_run_ids_are_whole_on_80_columns_and_in_pipes_and_any_unique_prefix_works(home):
    tag = new_design(home)["tag"]
    learned = run_cli("learn", tag, "--sessions", "2", *TINY, home=home, check=True, env={"COLUMNS": "80"})
    ids = [r["id"] for r in json.loads(run_cli("runs", "--json", home=home, check=True).stdout)]
    assert len(ids) == 2 and all(len(i) > 24 for i in ids)
    listing = run_cli("runs", home=home, check=True, env={"COLUMNS": "80"}).stdout
    for rid in ids:
        assert rid in learned.stdout and rid in learned.stderr and rid in listing
    assert max(len(line) for line in listing.splitlines()) <= 80
    words = listing.split()
    assert "finished" in words and "defaults" in words and "done" in words, listing  # no word broken in two
    prefix = ids[0][:-3]
    ev = json.loads(run_cli("eval", prefix, "--env", "sim:desert", "--json", home=home, check=True).stdout)
    assert ev["run"] == ids[0]
    resumed = run_cli("learn", "--resume", prefix, home=home)
    assert resumed.returncode == 2 and f"run {ids[0]} is already finished" in resumed.stderr
    cmp = json.loads(run_cli("compare", prefix, "--out", str(home / "r" / "index.html"), "--json", home=home,
                             check=True).stdout)
    assert cmp["groups"][0]["runs"] == [ids[0]]
    for bad, needle in ((ids[0][:5] + "%", "not found"), (ids[0][:8], "ambiguous")):
        out = run_cli("eval", bad, "--env", "sim:desert", home=home)
        assert out.returncode == 2 and needle in out.stderr, out.stderr


def run_in_terminal(args, home, timeout=300):
    """Run chelonia with stdout and stderr on a pseudo-terminal; everything it printed."""
    pid, fd = pty.fork()
    if pid == 0:
        os.chdir(ROOT)
        os.environ.update({"CHELONIA_HOME": str(home), "COLUMNS": "100", "TERM": "xterm"})
        os.execv(sys.executable, [sys.executable, "-m", "chelonia", *args])
    out = b""
    while True:
        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            break
        try:
            chunk = os.read(fd, 65536)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, out.decode(errors="replace")[-2000:]
    return out.decode(errors="replace")


def test_learn_shows_progress_with_eta_on_a_terminal_and_nothing_extra_otherwise(home):
    tag = new_design(home)["tag"]
    screen = run_in_terminal(["learn", tag, "--sessions", "2", *TINY], home)
    assert "learning: rollouts" in screen and "sessions 2/2" in screen and "ETA" in screen and "10/10" in screen
    piped = run_cli("learn", tag, "--sessions", "2", "--seed", "5", *TINY, home=home, check=True)
    assert "ETA" not in piped.stderr and "\x1b[" not in piped.stderr
    assert [l.split()[0] for l in piped.stderr.splitlines()] == ["run", "run"]
    as_json = run_cli("learn", tag, "--seed", "9", "--json", *TINY, home=home, check=True)
    assert as_json.stderr == "" and json.loads(as_json.stdout)["runs"][0]["status"] == "finished"


def design_row(home, tag):
    return json.loads(run_cli("design", "show", tag, "--json", home=home, check=True).stdout)


def test_a_design_keeps_its_first_label_and_parent_until_design_label_changes_them(home):
    a = new_design(home, "--label", "loggerhead")["tag"]
    b = new_design(home, "--fin", "natator", "--label", "flatback", "--parent", a)["tag"]
    text = run_cli("design", "new", "--fin", "natator", "--label", "renamed", home=home, check=True).stdout
    assert f"{b} was registered before: it keeps its label 'flatback' and parent {a}" in text and "design label" in text
    shown = design_row(home, b)
    assert (shown["label"], shown["parent"]) == ("flatback", a)
    c = new_design(home, "--fin", "ellipse")["tag"]
    out = json.loads(run_cli("design", "label", b, "--label", "flatback v2", "--parent", c, "--json", home=home,
                             check=True).stdout)
    assert out == {"tag": b, "label": "flatback v2", "parent": c}
    shown = design_row(home, b)
    assert (shown["label"], shown["parent"]) == ("flatback v2", c)
    meta = json.loads((home / "designs" / b / "design.json").read_text())
    assert (meta["label"], meta["parent"]) == ("flatback v2", c)
    run_cli("design", "label", b, "--parent", "", home=home, check=True)
    assert design_row(home, b)["parent"] is None
    for args, needle in ((["design", "label", a, "--parent", a], "own ancestor"),
                         (["design", "label", a, "--parent", "feedfacecafe"], "not found"),
                         (["design", "label", a], "--label")):
        bad = run_cli(*args, home=home)
        lines = [l for l in bad.stderr.splitlines() if l.strip()]
        assert bad.returncode == 2 and len(lines) == 1 and needle in lines[0], (args, bad.stderr)
    assert design_row(home, a)["parent"] is None


def test_the_ledger_keeps_a_designs_first_label_parent_and_creation_time(tmp_path):
    from chelonia.store.ledger import Ledger

    with Ledger(tmp_path) as ledger:
        ledger.add_design("abcdef123456", "b", "first", None, {}, "caretta", "/x", {})
        created = ledger.design("abcdef123456").created
        ledger.add_design("abcdef123456", "b", "second", "feedfacecafe", {}, "caretta", "/y", {"BUILD.md": "0"})
        row = ledger.design("abcdef123456")
        assert (row.label, row.parent, row.created, row.folder) == ("first", None, created, "/y")
        assert ledger.artifacts("abcdef123456") == {"BUILD.md": "0"}
        assert ledger.set_lineage("abcdef123456", label="third").label == "third"


def test_parameter_names_are_whole_on_80_columns(home):
    listing = run_cli("design", "params", home=home, check=True, env={"COLUMNS": "80"}).stdout
    names = [r["parameter"] for r in json.loads(run_cli("design", "params", "--json", home=home, check=True).stdout)]
    words = set(listing.split())
    assert [n for n in names if n not in words] == []
    assert max(len(line) for line in listing.splitlines()) <= 80
