import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def pytest_configure(config):
    """The tests stop processes as a terminal would. A suite started in the background of a script, or
    under nohup, inherits SIGINT (and SIGHUP) ignored, and every child would inherit that too: chelonia
    rightly leaves an ignored signal ignored, and the stop tests would see nothing stop."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is signal.SIG_IGN:
            signal.signal(sig, signal.SIG_DFL)


def wait_until(predicate, timeout: float, every: float) -> bool:
    """Poll `predicate` every `every` s until it holds (True) or `timeout` s have passed (False)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return True
        time.sleep(every)
    return False


def require_tool(name: str) -> str:
    """The path of an external program the test uses as a real client. Missing: skip with a reason
    locally, fail in CI (CHELONIA_REQUIRE_TOOLS=1, set by .ci/run)."""
    path = shutil.which(name)
    if path is None:
        if os.environ.get("CHELONIA_REQUIRE_TOOLS") == "1":
            pytest.fail(f"{name} is required here (CHELONIA_REQUIRE_TOOLS=1) but not installed")
        pytest.skip(f"{name} not installed (CI installs it; see .ci/run)")
    return path


def run_cli(*args: str, home: Path, check: bool = False, timeout: float = 600, env: dict | None = None):
    """Run the real `chelonia` command in a subprocess."""
    full_env = {**os.environ, "CHELONIA_HOME": str(home), **(env or {})}
    proc = subprocess.run([sys.executable, "-m", "chelonia", *args], capture_output=True, text=True,
                          env=full_env, timeout=timeout, cwd=ROOT)
    if check and proc.returncode != 0:
        raise AssertionError(f"chelonia {' '.join(args)} exited {proc.returncode}: {proc.stderr}")
    return proc


@pytest.fixture
def home(tmp_path: Path) -> Path:
    h = tmp_path / "home"
    h.mkdir()
    return h


@pytest.fixture(scope="session")
def default_design():
    from chelonia.design import CrawlerDesign

    return CrawlerDesign()


@pytest.fixture(scope="session")
def default_files(default_design):
    """Every artifact of the default design, rendered once per test session."""
    from chelonia.fabricate.render import render_files

    files, summary = render_files(default_design)
    return files, summary


@pytest.fixture(scope="session")
def design_home(tmp_path_factory):
    """A home holding the default design, made once by the command line; tests copy it before writing."""
    home = tmp_path_factory.mktemp("design-home")
    tag = json.loads(run_cli("design", "new", "--json", home=home, check=True).stdout)["tag"]
    return home, tag
