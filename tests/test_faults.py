"""The fault suite: kill -9 at random points of `learn`, of `codesign` and of a robot run on the servo
emulator, each resumed and compared with an uninterrupted run (bit-identical rewards, no row lost); eight
processes writing one ledger at once; hostile files (entity expansion, a 1 GB file, deep nesting, `../`
names) refused in one line. Each part adds its row to the table printed at the end (run with -s to see
it): points tried, resumed bit-identical, rows lost.

The kill points are drawn from a seeded generator (FAULT_SEED, default 25), so a failure is repeatable."""
import json
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, wait_until
from tests.inprocess import run_here

RNG = random.Random(int(os.environ.get("FAULT_SEED", "25")))
TABLE: dict[str, dict] = {}
LEARN = ["--iterations", "3", "--rollouts", "6", "--seed", "4"]  # 3 x (6 + 1) = 21 rollouts


@pytest.fixture(scope="module", autouse=True)
def table():
    yield TABLE
    if TABLE:
        lines = ["", f"{'fault':<34} {'points tried':>12} {'resumed bit-identical':>22} {'rows lost':>10}"]
        for name, row in TABLE.items():
            lines.append(f"{name:<34} {row['tried']:>12} {row['identical']:>22} {row['lost']:>10}")
        print("\n".join(lines))
        out = os.environ.get("CHELONIA_FAULT_TABLE")
        if out:
            Path(out).write_text(json.dumps(TABLE, indent=2) + "\n")


def record(name: str, tried: int, identical: int | str, lost: int, **extra) -> None:
    TABLE[name] = {"tried": tried, "identical": identical, "lost": lost, **extra}


def sql(home: Path, query: str, *args):
    db = sqlite3.connect(home / "chelonia.sqlite", timeout=30)
    try:
        return db.execute(query, args).fetchall()
    except sqlite3.Error:
        return []
    finally:
        db.close()


def committed(home: Path) -> int:
    got = sql(home, "SELECT COUNT(*) FROM rollouts")
    return got[0][0] if got else 0


def start(home: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "CHELONIA_HOME": str(home)}
    return subprocess.Popen([sys.executable, "-m", "chelonia", *args], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def kill_at(proc: subprocess.Popen, home: Path, rows: int, timeout: float = 300) -> int:
    """kill -9 `proc` once the ledger holds `rows` rollouts; how many it held when the process died."""
    reached = wait_until(lambda: committed(home) >= rows or proc.poll() is not None, timeout, 0.002)
    assert reached and proc.poll() is None, f"the process ended before {rows} rollouts: {proc.stderr.read()}"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return committed(home)


def results(home: Path, run_id: str):
    """(k, n, reward, theta) of each trial's last attempt, and each iteration's mean reward."""
    last = {}
    for k, n, attempt, reward, theta in sql(home, "SELECT k, n, attempt, reward, theta FROM rollouts WHERE run=? "
                                                  "ORDER BY k, n, attempt", run_id):
        last[(k, n)] = (k, n, reward, theta)
    means = [r[0] for r in sql(home, "SELECT mean_reward FROM iterations WHERE run=? ORDER BY k", run_id)]
    return [last[key] for key in sorted(last)], means


def compare(reference, resumed) -> tuple[bool, int]:
    """(bit-identical, rows lost): the resumed run against the uninterrupted one."""
    ref_rows, ref_means = reference
    rows, means = resumed
    lost = len({(r[0], r[1]) for r in ref_rows} - {(r[0], r[1]) for r in rows})
    return rows == ref_rows and means == ref_means, lost


def here(home: Path, *args: str) -> str:
    """The command line in this process (no interpreter start-up): its stdout; AssertionError if it fails."""
    code, out, err = run_here(*args, home=home)
    assert code == 0, (args, err)
    return out


def only_run(home: Path) -> str:
    (row,) = sql(home, "SELECT id FROM runs")
    return row[0]


@pytest.fixture
def fresh(design_home, tmp_path):
    """A new copy of the design's home for each use."""
    count = iter(range(1000))

    def make() -> Path:
        home = tmp_path / f"home{next(count)}"
        shutil.copytree(design_home[0], home)
        return home

    return make, design_home[1]


def test_learn_killed_at_random_points_resumes_bit_identical(fresh):
    make, tag = fresh
    ref_home = make()
    here(ref_home, "learn", tag, *LEARN)
    reference = results(ref_home, only_run(ref_home))
    total = len(reference[0])
    points = sorted(RNG.sample(range(1, total - 1), 3))
    identical = lost = 0
    killed_at = []
    for point in points:
        home = make()
        killed_at.append(kill_at(start(home, "learn", tag, *LEARN), home, point))
        rid = only_run(home)
        here(home, "learn", "--resume", rid)
        same, missing = compare(reference, results(home, rid))
        identical += same
        lost += missing
    record("learn (sim), kill -9", len(points), identical, lost, killed_at_rows=killed_at, of=total)
    assert identical == len(points) and lost == 0, killed_at


@pytest.mark.slow
def test_codesign_killed_mid_study_resumes_to_the_same_candidates(fresh):
    make, tag = fresh
    args = [tag, "--budget", "2", "--sessions", "1", "--iterations", "2", "--rollouts", "4", "--seed", "0", "--json"]
    ref_home = make()
    reference = json.loads(here(ref_home, "codesign", *args))
    home = make()
    per_candidate = 2 * 5
    point = RNG.randrange(2, 2 * per_candidate - 1)  # somewhere in the first or second candidate's learning
    killed = kill_at(start(home, "codesign", *args), home, point)
    (study,) = sql(home, "SELECT id FROM studies")[0]
    resumed = json.loads(here(home, "codesign", "--resume", study, "--json"))

    def scored(study_out):
        return [(c["params"], c["score"], c["scores"]) for c in study_out["candidates"]]

    same = scored(resumed) == scored(reference)
    rows_ref = sql(ref_home, "SELECT COUNT(DISTINCT run || ':' || k || ':' || n) FROM rollouts")[0][0]
    rows = sql(home, "SELECT COUNT(DISTINCT run || ':' || k || ':' || n) FROM rollouts")[0][0]
    record("codesign (sim), kill -9", 1, int(same), max(0, rows_ref - rows), killed_at_rows=[killed])
    assert same and rows == rows_ref, (killed, scored(resumed), scored(reference))


@pytest.fixture
def emu():
    pytest.importorskip("dynamixel_sdk")
    pytest.importorskip("cv2")
    from hardware.emulator import ServoEmulator

    with ServoEmulator() as e:
        yield e


def robot_args(emu, home: Path, tag: str) -> list[str]:
    import cv2

    from hardware.camera import synthetic_frame
    from tests.hardware_world import START_PX

    frame = home.parent / "frame.png"
    if not frame.exists():
        cv2.imwrite(str(frame), synthetic_frame(START_PX))
    (home / "robot.toml").write_text("step_s = 0.01\nramp_s = 0.002\nramp_deg = 10.0\nmarker_side_cm = 5.0\n"
                                     "watchdog_s = 3.0\nlatency_ms = 50.0\n")
    return [tag, "--env", "hardware", "--iterations", "2", "--rollouts", "3", "--seed", "2", "--port", emu.port,
            "--camera", str(frame), "--reset", "manual:0", "--json"]


def test_a_robot_run_killed_at_random_trials_resumes_with_every_trial_once(fresh, emu):
    make, tag = fresh
    ref_home = make()
    here(ref_home, "learn", *robot_args(emu, ref_home, tag))
    reference = results(ref_home, only_run(ref_home))
    total = len(reference[0])  # 2 x (3 + 1) = 8 trials
    points = sorted(RNG.sample(range(1, total - 1), 2))
    identical = lost = 0
    killed_at = []
    for point in points:
        home = make()
        killed_at.append(kill_at(start(home, "learn", *robot_args(emu, home, tag)), home, point))
        rid = only_run(home)
        here(home, "learn", "--resume", rid, "--json")  # its robot settings are stored with the run
        assert not any(emu.torques().values())  # the resume's end turned the servos off again
        same, missing = compare(reference, results(home, rid))
        identical += same
        lost += missing
        valid = sql(home, "SELECT COUNT(*) FROM rollouts WHERE run=? AND valid=1", rid)[0][0]
        assert valid == total  # one valid attempt per trial: none lost, none twice
    record("robot on the emulator, kill -9", len(points), identical, lost, killed_at_rows=killed_at, of=total)
    assert identical == len(points) and lost == 0, killed_at


WRITER = """
import sys, time
from pathlib import Path
from chelonia.store.ledger import Ledger
home, go, me, n = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], int(sys.argv[4])
while not go.exists():
    time.sleep(0.001)
with Ledger(home) as led:
    led.add_run(me, 't', 'sim:poppy', 'groups', {}, 0, 1, n, owner=me)
    for i in range(n):
        led.add_rollout(me, 0, i, 0, 'sample', [[0.0]], 'd', float(i), True, None, {}, owner=me)
    led.release(me, me, 'finished')
"""


def test_eight_writers_on_one_ledger_lose_nothing(tmp_path):
    home, go, n = tmp_path / "home", tmp_path / "go", 60
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(home), str(go), f"w{i}", str(n)], cwd=ROOT,
                              stderr=subprocess.PIPE, text=True) for i in range(8)]
    time.sleep(1.0)
    t0 = time.monotonic()
    go.touch()
    errs = [p.communicate(timeout=300)[1] for p in procs]
    took = time.monotonic() - t0
    assert [p.returncode for p in procs] == [0] * 8, errs
    rows = sql(home, "SELECT COUNT(*) FROM rollouts")[0][0]
    runs = sql(home, "SELECT status, COUNT(*) FROM runs GROUP BY status")
    record("8 concurrent writers", 8, "-", 8 * n - rows, rows=rows, seconds=round(took, 1))
    assert rows == 8 * n and runs == [("finished", 8)] and sql(home, "SELECT COUNT(*) FROM leases")[0][0] == 0


def hostile_files(where: Path) -> dict[str, tuple[list[str], str]]:
    """name -> (design new arguments, a word the refusal names)."""
    where.mkdir()
    laughs = where / "laughs.svg"
    entities = "".join(f'<!ENTITY l{i} "{"&l%d;" % (i - 1) * 10 if i else "lol"}">' for i in range(10))
    laughs.write_text(f'<?xml version="1.0"?><!DOCTYPE svg [{entities}]>'
                      '<svg xmlns="http://www.w3.org/2000/svg"><text>&l9;</text></svg>')
    huge = where / "huge.svg"
    with open(huge, "wb") as f:
        f.truncate(2**30)  # 1 GB, sparse
    deep = where / "deep.svg"
    deep.write_text('<svg xmlns="http://www.w3.org/2000/svg">' + "<g>" * 100_000 + "</g>" * 100_000 + "</svg>")
    deep_dxf = where / "deep.dxf"
    _self_inserting_dxf(deep_dxf)
    big_toml = where / "big.toml"
    with open(big_toml, "wb") as f:
        f.truncate(2**30)
    deep_toml = where / "deep.toml"
    deep_toml.write_text("x = " + "[" * 50_000 + "]" * 50_000 + "\n")
    point = ["--fin-root", "0,0", "--fin-tip", "10,0"]
    return {
        "billion laughs (SVG)": (["--fin", str(laughs), *point], "laughs.svg"),
        "1 GB file": (["--fin", str(huge), *point], "MB"),
        "deep nesting (SVG)": (["--fin", str(deep), *point], "deep.svg"),
        "a block inserting itself (DXF)": (["--fin", str(deep_dxf), *point], "deep.dxf"),
        "1 GB design file (TOML)": (["--from", str(big_toml)], "--from"),
        "deep nesting (TOML)": (["--from", str(deep_toml)], "--from"),
        "../ in the fin's name": (["--set", "fin.shape=../../../etc/passwd"], "fin.shape"),
    }


def _self_inserting_dxf(path: Path) -> None:
    ezdxf = pytest.importorskip("ezdxf")
    doc = ezdxf.new()
    block = doc.blocks.new("LOOP")
    block.add_lwpolyline([(0, 0), (10, 0), (10, 5)], close=True)
    block.add_blockref("LOOP", (1, 1))
    doc.modelspace().add_blockref("LOOP", (0, 0))
    doc.saveas(path)


def test_hostile_files_and_names_are_refused_in_one_line(design_home, tmp_path):
    home = tmp_path / "home"
    shutil.copytree(design_home[0], home)
    before = sql(home, "SELECT tag FROM designs")
    refused = 0
    cases = hostile_files(tmp_path / "files")
    for name, (args, needle) in cases.items():
        t0 = time.monotonic()
        code, _, err = run_here("design", "new", *args, home=home)
        lines = [line for line in err.splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1 and needle in lines[0], (name, err[-2000:])
        assert "Traceback" not in err and time.monotonic() - t0 < 60, name
        refused += 1
    # a label with ../ is text: the files go into the design's own folder, nothing outside the home
    outside = sorted(p.name for p in tmp_path.iterdir())
    made = json.loads(here(home, "design", "new", "--fin", "ellipse", "--label", "../../../escaped", "--json"))
    assert Path(made["folder"]).resolve().parent == (home / "designs").resolve()
    assert sorted(p.name for p in tmp_path.iterdir()) == outside and not (tmp_path / "escaped").exists()
    assert len(sql(home, "SELECT tag FROM designs")) == len(before) + 1  # no row for any refused file
    record("hostile files and names (refused)", len(cases) + 1, "-", 0, refused=refused)
