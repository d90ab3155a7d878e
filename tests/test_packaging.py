"""A wheel and an sdist built from the repo work like the checkout: every package data file, the
license, the test helpers and golden data; no deprecation warnings while building; `--version`."""
import shutil
import subprocess
import sys
import tarfile
import zipfile

import pytest

from tests.conftest import ROOT, run_cli

PACKAGES = ("chelonia", "laminate", "fins", "hardware", "learning")


def source_files() -> list[str]:
    """What a fresh clone has: the tracked files (and new ones not ignored), no build leftovers such as
    the editable install's egg-info, whose file list would otherwise fill gaps in the manifest."""
    return subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], capture_output=True,
                          text=True, cwd=ROOT, check=True).stdout.split()


@pytest.fixture(scope="module")
def dist(tmp_path_factory):
    """From a clean copy of the sources: the sdist and the wheel built from it (python -m build), and a
    wheel built straight from the tree, as `pip install .` does."""
    src, out = tmp_path_factory.mktemp("src"), tmp_path_factory.mktemp("dist")
    for name in source_files():
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    log = ""
    for args, where in (([], out), (["--wheel"], out / "direct")):
        proc = subprocess.run([sys.executable, "-m", "build", *args, "--outdir", str(where), str(src)],
                              capture_output=True, text=True, timeout=600, cwd=out)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        log += proc.stdout + proc.stderr
    return out, log


def tracked(*paths: str) -> list[str]:
    return subprocess.run(["git", "ls-files", *paths], capture_output=True, text=True, cwd=ROOT,
                          check=True).stdout.split()


def test_the_build_prints_no_deprecation_warning(dist):
    _, log = dist
    assert "deprecat" not in log.lower(), [l for l in log.splitlines() if "eprecat" in l][:3]


@pytest.mark.parametrize("kind", ["from the sdist", "from the tree"])
def test_the_wheel_holds_every_package_data_file_and_the_license(dist, kind):
    out, _ = dist
    (wheel,) = (out if kind == "from the sdist" else out / "direct").glob("chelonia-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    data = [p for p in tracked(*PACKAGES) if not p.endswith(".py")]
    assert "learning/sim/default_morphology.json" in data
    assert [p for p in data if p not in names] == []
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheel).read(meta).decode()
    assert "License-Expression: MIT" in text
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)


def test_the_wheel_marks_every_package_typed_and_carries_the_project_metadata(dist):
    out, _ = dist
    (wheel,) = out.glob("chelonia-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert [p for p in PACKAGES if f"{p}/py.typed" not in names] == []
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheel).read(meta).decode()
    classifiers = [line.split(": ", 1)[1] for line in text.splitlines() if line.startswith("Classifier: ")]
    assert "Typing :: Typed" in classifiers and "Programming Language :: Python :: 3.11" in classifiers
    assert "Intended Audience :: Science/Research" in classifiers
    assert "Author: The chelonia authors" in text and "Keywords: " in text


def test_the_unpacked_wheel_finds_its_data_outside_the_checkout(dist, tmp_path):
    """The failure a non-editable install had: the default morphology file was not installed."""
    out, _ = dist
    (wheel,) = out.glob("chelonia-*.whl")
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import learning.sim.morphology as m; "
            "assert m.__file__.startswith(sys.argv[1]), m.__file__; m.default_morphology(); print('ok')")
    proc = subprocess.run([sys.executable, "-c", code, str(site)], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_the_sdist_carries_the_tests_their_helpers_and_golden_data(dist):
    out, _ = dist
    (sdist,) = out.glob("chelonia-*.tar.gz")
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    wanted = [p for p in tracked("tests", "LICENSE", "docs", ".ci", "Makefile", "README.md", "examples")]
    assert "tests/golden/default.json" in wanted and "tests/hardware_world.py" in wanted
    assert "examples/gym_cma.py" in wanted
    assert [p for p in wanted if p not in names] == []


def test_version(home):
    out = run_cli("--version", home=home)
    assert out.returncode == 0 and out.stdout.strip() == "chelonia 0.1.0", (out.stdout, out.stderr)


def test_license_file_is_the_mit_license():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in text
