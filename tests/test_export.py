"""`chelonia export runs`: one row per rollout attempt, read back with pandas (CSV) and pyarrow (Parquet) as
the ledger has it; bad requests refused with one line and nothing written."""

import json
import shutil
import sqlite3

import pytest

from tests.inprocess import run_here


@pytest.fixture(scope="module")
def learned(design_home, tmp_path_factory):
    """A home with two small finished runs of the default design (poppy and desert)."""
    source, tag = design_home
    home = tmp_path_factory.mktemp("export") / "home"
    shutil.copytree(source, home)
    for env in ("sim:poppy", "sim:desert"):
        code, out, err = run_here("learn", tag, "--env", env, "--iterations", "2", "--rollouts", "3", "--json",
                                  home=home)
        assert code == 0, err
    return home, tag


def ledger_rows(home):
    with sqlite3.connect(home / "chelonia.sqlite") as db:
        return db.execute("SELECT r.id, r.tag, r.env, r.algo, o.k, o.n, o.attempt, o.kind, o.reward, o.valid, "
                          "o.info FROM rollouts o JOIN runs r ON r.id = o.run ORDER BY r.created, r.id, o.k, o.n, "
                          "o.attempt").fetchall()


def test_csv_and_parquet_hold_every_rollout_as_the_ledger_has_it(learned, tmp_path):
    pd = pytest.importorskip("pandas")
    pq = pytest.importorskip("pyarrow.parquet")
    home, tag = learned
    csv_path, parquet_path = tmp_path / "runs.csv", tmp_path / "runs.parquet"
    code, out, err = run_here("export", "runs", "--csv", str(csv_path), "--parquet", str(parquet_path), "--json",
                              home=home)
    assert code == 0, err
    summary = json.loads(out)
    expected = ledger_rows(home)
    assert summary["rows"] == len(expected) == 2 * 2 * (3 + 1) and summary["runs"] == 2
    frame = pd.read_csv(csv_path)
    table = pq.read_table(parquet_path).to_pandas()
    for got in (frame, table):
        assert list(got.columns[:9]) == ["run", "design", "label", "fin", "env", "algo", "config", "seed", "run_status"]
        assert [
            (r.run, r.design, r.env, r.algo, r.iteration, r.rollout, r.attempt, r.kind, r.reward, bool(r.valid))
            for r in got.itertuples()
        ] == [(e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], bool(e[9])) for e in expected]
        assert set(got["env"]) == {"sim:poppy", "sim:desert"} and set(got["design"]) == {tag}
        assert set(got["kind"]) == {"sample", "mean"} and set(got["run_status"]) == {"finished"}
        assert got["final"].all() and got["study"].isna().all()
        # what the simulator reported for each trial, as numbers; its trajectories left out
        info = json.loads(expected[0][10])
        assert got["distance_cm"].iloc[0] == info["distance_cm"] and "commanded_rad" not in got.columns
    schema = pq.read_schema(parquet_path)
    assert str(schema.field("reward").type) == "double" and str(schema.field("iteration").type) == "int64"
    assert str(schema.field("valid").type) == "bool"


def test_one_run_or_one_design_only(learned, tmp_path):
    pd = pytest.importorskip("pandas")
    home, tag = learned
    code, out, _ = run_here("runs", "--json", home=home)
    first = json.loads(out)[0]["id"]
    path = tmp_path / "one.csv"
    assert run_here("export", "runs", first[:-2], "--csv", str(path), home=home)[0] == 0
    assert set(pd.read_csv(path)["run"]) == {first}
    assert run_here("export", "runs", "--design", tag[:6], "--csv", str(path), home=home)[0] == 0
    assert len(set(pd.read_csv(path)["run"])) == 2


@pytest.mark.parametrize(
    "args, words",
    [
        ([], "name a file with --csv PATH and/or --parquet PATH"),
        (["nosuchrun", "--csv", "{tmp}/x.csv"], "run 'nosuchrun' not found"),
        (["--csv", "{tmp}/no/such/folder/x.csv"], "does not exist"),
    ],
)
def test_bad_requests_are_one_line_exit_2_and_write_nothing(learned, tmp_path, args, words):
    home, _ = learned
    code, _, err = run_here("export", "runs", *[a.format(tmp=tmp_path) for a in args], home=home)
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []
