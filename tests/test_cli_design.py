"""The design commands end to end, through the real console entry point."""
import json

from chelonia.design import CrawlerDesign
from tests.conftest import run_cli


def test_design_new_json_prints_tag_and_paths(home):
    out = run_cli("design", "new", "--json", "--label", "first", home=home, check=True)
    data = json.loads(out.stdout)
    assert data["tag"] == CrawlerDesign().tag and data["checks_ok"] and data["label"] == "first"
    for rel, path in data["files"].items():
        assert (home / "designs" / data["tag"] / rel).is_file(), rel
    assert {"body/pass2-release.dxf", "fins/outline.dxf", "horns/coupon.stl", "BUILD.md", "design.json"} <= set(data["files"])
    meta = json.loads((home / "designs" / data["tag"] / "design.json").read_text())
    assert meta["tag"] == data["tag"] and all(c["ok"] for c in meta["checks"]["body"])
    assert set(meta["artifacts"]) == set(data["files"]) - {"design.json"}


def test_bad_input_exits_2_with_one_line_and_writes_nothing(home):
    for args in (["--set", "body.width_mm=-3"], ["--set", "arm.length_mm=25"], ["--fin", "octopus"],
                 ["--set", "nonsense"], ["--set", "servo.profile=mg996r"], ["--parent", "ffffffffffff"],
                 ["--set", "arm.fin_neutral_deg=45"], ["--set", "arm.fin_up_deg=0", "--set", "arm.fin_neutral_deg=10"]):
        out = run_cli("design", "new", *args, home=home)
        assert out.returncode == 2, (args, out.stderr)
        lines = [l for l in out.stderr.splitlines() if l.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, out.stderr)
        assert "Traceback" not in out.stderr
    said = {a: run_cli("design", "new", *a.split(), home=home).stderr for a in ("--fin octopus", "--set body.width_mm=abc")}
    assert "neither a fin of the library (caretta, natator, rectangle, ellipse)" in said["--fin octopus"]
    assert "body.width_mm = 'abc': must be a number in [80, 300]" in said["--set body.width_mm=abc"]
    neutral = run_cli("design", "new", "--set", "arm.fin_neutral_deg=45", home=home).stderr
    assert "arm.fin_neutral_deg = 45: must lie within the fin joint's limits, in [-55, 35] deg" in neutral
    assert not (home / "designs").exists() or not any((home / "designs").iterdir())


def test_a_pitched_fin_is_simulated_only_when_forced_since_its_mount_cannot_be_cut(home):
    refused = run_cli("design", "new", "--fin", "rectangle", "--set", "fin.pitch_deg=60", home=home)
    assert refused.returncode == 2 and "fin.pitch_deg = 60: the cut files hold the fin flat" in refused.stderr
    assert not (home / "designs").exists() or not any((home / "designs").iterdir())
    forced = json.loads(run_cli("design", "new", "--fin", "rectangle", "--set", "fin.pitch_deg=60", "--force",
                                "--json", home=home, check=True).stdout)
    assert not forced["checks_ok"]
    meta = json.loads((home / "designs" / forced["tag"] / "design.json").read_text())
    assert [c["ok"] for c in meta["checks"]["mount"]] == [False]


def test_failed_check_is_refused_unless_forced(home, tmp_path):
    # a traced fin whose blade hangs on a 0.8 mm neck: a valid outline, but a ligament too thin to cut
    neck = [(12, -8), (40, -8), (40, -0.4), (44, -0.4), (44, -15), (90, -15), (90, 15), (44, 15), (44, 0.4),
            (40, 0.4), (40, 8), (12, 8)]
    fin = tmp_path / "necked.csv"
    fin.write_text("\n".join(f"{x},{y}" for x, y in neck))
    out = run_cli("design", "new", "--fin", str(fin), "--fin-root", "12,0", home=home)
    assert out.returncode == 2 and "min-ligament" in out.stderr and "--force" in out.stderr
    assert not (home / "designs").exists() or not any((home / "designs").iterdir())
    forced = run_cli("design", "new", "--json", "--force", "--fin", str(fin), "--fin-root", "12,0", home=home,
                     check=True)
    data = json.loads(forced.stdout)
    assert not data["checks_ok"]
    meta = json.loads((home / "designs" / data["tag"] / "design.json").read_text())
    failed = [c for c in meta["checks"]["fins"] if not c["ok"]]
    assert [c["name"] for c in failed] == ["min-ligament"] and failed[0]["where"]


def test_a_sheet_larger_than_the_laser_bed_is_refused_up_front(home):
    out = run_cli("design", "new", "--set", "cut.bed_width_mm=300", "--set", "cut.bed_height_mm=150", home=home)
    assert out.returncode == 2 and out.stderr.startswith("error: cut.bed_height_mm = 150: the body sheet is")


def test_list_show_diff(home):
    a = json.loads(run_cli("design", "new", "--json", home=home, check=True).stdout)["tag"]
    b = json.loads(run_cli("design", "new", "--json", "--fin", "natator", "--parent", a[:6],
                           "--set", "body.width_mm=140", home=home, check=True).stdout)["tag"]
    listed = json.loads(run_cli("design", "list", "--json", home=home, check=True).stdout)
    assert [r["tag"] for r in listed] == [a, b] and listed[1]["parent"] == a
    shown = json.loads(run_cli("design", "show", b[:6], "--json", home=home, check=True).stdout)
    assert shown["spec"]["body"]["width_mm"] == 140.0 and shown["parent"] == a
    diff = json.loads(run_cli("design", "diff", a, b, "--json", home=home, check=True).stdout)
    assert {r["parameter"] for r in diff["changed"]} == {"body.width_mm", "fin.shape", "fin.span_ratio"} - {"fin.span_ratio"}
    missing = run_cli("design", "show", "deadbeef", home=home)
    assert missing.returncode == 2 and "not found" in missing.stderr


def test_design_params_markdown_matches_the_docs(home):
    from pathlib import Path

    out = run_cli("design", "params", "--markdown", home=home, check=True).stdout
    doc = Path(__file__).resolve().parent.parent / "docs" / "parameters.md"
    assert doc.read_text() == out, "docs/parameters.md is stale: chelonia design params --markdown > docs/parameters.md"
    assert "`body.width_mm` | mm | 130.0 | in [80, 300]" in out


def test_unwritable_home_is_a_user_error(tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    out = run_cli("design", "new", home=blocker / "home")
    assert out.returncode == 2 and "cannot write" in out.stderr and "Traceback" not in out.stderr
