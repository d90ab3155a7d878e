"""The command line as a reader meets it: every command's help names each option's value (none after a
flag) and says what it is for; command descriptions are whole sentences in the listing; the robot's
--reset is the same option everywhere; the live progress keeps its times whole at 80 columns; the
hardware dry run is text, not Python lists."""

import io
import re

import pytest
import typer.main
from rich.console import Console
from typer.testing import CliRunner

from chelonia.cli.app import app


def commands(cmd=None, path=()):
    cmd = cmd or typer.main.get_command(app)
    yield path, cmd
    for name, sub in getattr(cmd, "commands", {}).items():
        yield from commands(sub, path + (name,))


ALL = [path for path, _ in commands()]


def help_text(path, width=100) -> str:
    out = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": str(width), "TERM": "dumb"})
    assert out.exit_code == 0, out.output
    return out.output


@pytest.mark.parametrize("path", ALL, ids=lambda p: " ".join(p) or "chelonia")
def test_no_type_is_shown_after_a_flag_and_values_keep_theirs(path):
    text = help_text(path)
    assert "<bool>" not in text
    assert re.search(r"--help\s+Show this message", text), text


def test_square_brackets_in_help_are_shown_not_read_as_markup():
    assert "chelonia[export]" in help_text(("export", "runs"), width=140)


def test_options_that_take_a_value_still_show_its_type():
    text = help_text(("learn",))
    assert re.search(r"--iterations\s+<int>", text) and re.search(r"--dry-run\s+hardware:", text), text


def test_every_option_and_argument_says_what_it_is_for():
    missing = [
        (" ".join(path), p.name)
        for path, cmd in commands()
        for p in cmd.params
        if p.name != "help" and not (getattr(p, "help", None) or "").strip()
    ]
    assert missing == []
    text = help_text(("learn",))
    for option in ("--iterations", "--seed"):
        assert re.search(rf"{option}\s+<int>\s+\w", text), (option, text)
    assert re.search(r"--repeats\s+<int>\s+\w", help_text(("play",)))
    assert re.search(r"--repeats\s+<int>\s+\w", help_text(("eval",)))


def test_each_command_is_listed_with_a_whole_first_paragraph_and_no_paragraph_is_broken():
    import inspect

    for path, cmd in commands():
        paragraphs = inspect.cleandoc(cmd.help or "").split("\n\n")
        assert paragraphs[0] and paragraphs[0].endswith("."), (path, paragraphs[0])
        assert [p for p in paragraphs if "\n" in p] == [], path  # the rich help keeps a paragraph's line breaks
    listing = help_text((), width=80)
    assert "learn each\n" not in listing and "one's gait, keep the best." in listing.replace("\n│", " ")


def test_the_robot_reset_is_one_option_with_one_default_in_learn_eval_and_play():
    found = {}
    for path, cmd in commands():
        for p in cmd.params:
            if "--reset" in getattr(p, "opts", ()) and path != ("hardware", "check"):
                found[path] = (p.default, p.help)
    assert set(found) == {("learn",), ("eval",), ("play",)}
    assert len(set(found.values())) == 1
    default, text = next(iter(found.values()))
    assert default is None and "default: the robot file's, else manual" in text


def test_the_live_progress_keeps_its_times_whole_at_80_columns(monkeypatch):
    from chelonia.cli import progress

    class Ledger:
        def __init__(self, home):
            pass

        def run(self, rid):
            return {"iterations": 10, "rollouts": 20}

        def rollouts_done(self, ids):
            return {i: 37 for i in ids}

        def progress(self, ids):
            return {i: (3, 12.34, "running") for i in ids}

        def close(self):
            pass

    monkeypatch.setattr(progress, "Ledger", Ledger)
    console = Console(file=io.StringIO(), width=80, force_terminal=True, color_system=None)
    ids = ["5254b1-groups-poppy-s0-1a2b3c", "5254b1-groups-poppy-s1-1a2b3d"]
    with progress.RunProgress("unused", ids, "learning", console=console) as shown:
        shown.bar.refresh()
    frames = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", console.file.getvalue().split("\r")[-1])
    last = [line for line in frames.splitlines() if line.strip()]
    assert len(last) == 3, last
    for line in last:
        assert re.search(r"\d+:\d\d:\d\d ETA", line) and "…" not in line, line
    assert ids[0] in last[1] and "37/210" in last[1] and "74/420" in last[0]


def test_the_dry_run_is_text_a_line_per_joint():
    from chelonia.cli.learn import dry_run_lines

    traj = [[[512, 500, 400, 600], [530, 490, 410, 590]]] * 5
    lines = dry_run_lines(
        "abc123",
        "xl320",
        ["fin_left", "fin_right", "base_left", "base_right"],
        [[200, 824], [200, 824], [300, 724], [300, 724]],
        traj,
    )
    text = "\n".join(lines)
    assert "[" not in text and "), (" not in text and "/" not in text
    assert "  fin_left    200 to 824" in lines
    assert "  fin_left    512 530" in lines and "  base_right  600 590" in lines
    assert sum(1 for l in lines if l.startswith("trajectory")) == 3 and "trajectory 1 of 5" in text
