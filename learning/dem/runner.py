"""Run LIGGGHTS headless, one process, in a working directory, and read what it wrote."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PACKAGE = "liggghts"  # the Debian package that ships the executable
EXECUTABLE_ENV = "CHELONIA_LIGGGHTS"  # names another executable (a path or a name on PATH)


class DemError(RuntimeError):
    """LIGGGHTS is missing or a deck failed: the message is one line for the user."""


@dataclass(frozen=True)
class Run:
    workdir: Path
    seconds: float  # wall time of the LIGGGHTS process
    atoms: int  # grains at the end (fewer than poured means some left the domain)


def executable(name: str | None = None) -> str:
    """The LIGGGHTS executable: `name`, else $CHELONIA_LIGGGHTS, else `liggghts` on PATH."""
    wanted = name or os.environ.get(EXECUTABLE_ENV) or "liggghts"
    found = shutil.which(wanted)
    if found is None:
        raise DemError(f"LIGGGHTS executable {wanted!r} not found: install the Debian package "
                       f"'{PACKAGE}' (apt-get install {PACKAGE}) or set {EXECUTABLE_ENV}")
    return found


def run_deck(workdir: Path, deck: str, exe: str | None = None, timeout: float = 3600.0) -> Run:
    """Write `deck` as in.deck in `workdir` and run it there, single-process. A failed deck raises
    DemError with LIGGGHTS's own ERROR line (its full output stays in workdir/screen.txt)."""
    path = executable(exe)
    workdir = Path(workdir)
    (workdir / "in.deck").write_text(deck)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    with open(workdir / "screen.txt", "w") as screen:
        # the screen output cannot be switched off: LIGGGHTS 3.8 crashes writing mesh messages with -screen none
        try:
            proc = subprocess.run([path, "-in", "in.deck", "-echo", "none", "-log", "log.txt", "-nocite"],
                                  cwd=workdir, stdout=screen, stderr=subprocess.STDOUT, timeout=timeout, env=env)
        except subprocess.TimeoutExpired:
            raise DemError(f"LIGGGHTS deck in {workdir} did not finish within {timeout:.0f} s") from None
    seconds = time.perf_counter() - t0
    text = (workdir / "screen.txt").read_text(errors="replace")
    if proc.returncode != 0:
        raise DemError(error_line(text) or f"LIGGGHTS exited with code {proc.returncode} (see {workdir}/screen.txt)")
    return Run(workdir, seconds, final_atoms(text))


def error_line(text: str) -> str | None:
    """LIGGGHTS's first `ERROR: ...` line, without the source location."""
    for line in text.splitlines():
        if line.startswith("ERROR"):
            return re.sub(r"\s*\(\S+\.(cpp|h):\d+\)\s*$", "", line.strip())
    return None


def final_atoms(text: str) -> int:
    found = re.findall(r"Loop time of \S+ on \d+ procs for \d+ steps with (\d+) atoms", text)
    return int(found[-1]) if found else 0


def read_averages(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A `fix ave/time` file: (steps (K,), values (K, C))."""
    rows = [line.split() for line in Path(path).read_text().splitlines() if line.strip() and not line.startswith("#")]
    if not rows:
        return np.empty(0, dtype=int), np.empty((0, 0))
    data = np.array(rows, dtype=float)
    return data[:, 0].astype(int), data[:, 1:]


def read_dump(path: Path) -> dict[str, np.ndarray]:
    """A LAMMPS custom dump of one snapshot: column name -> values, and "step" -> its time step (a
    0-d array)."""
    lines = Path(path).read_text().splitlines()
    step = int(lines[lines.index("ITEM: TIMESTEP") + 1])
    at = next(i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS"))
    names = lines[at].split()[2:]
    data = np.array([line.split() for line in lines[at + 1:] if line.strip()], dtype=float).reshape(-1, len(names))
    return {"step": np.asarray(step), **{n: data[:, k] for k, n in enumerate(names)}}


def read_mesh_stress(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A `dump mesh/vtk ... stresscomponents` snapshot (legacy ASCII VTK, one triangle per cell, in
    the order of the STL the mesh was read from): (triangles (T, 3, 3), force per area (T, 3)) of the
    grains on each triangle at that step."""
    tokens = Path(path).read_text().split()
    at = tokens.index("POINTS")
    n = int(tokens[at + 1])
    points = np.array(tokens[at + 3:at + 3 + 3 * n], dtype=float).reshape(-1, 3, 3)
    at = tokens.index("stress")
    cells = int(tokens[at + 2])
    stress = np.array(tokens[at + 4:at + 4 + 3 * cells], dtype=float).reshape(cells, 3)
    if len(points) != cells:
        raise DemError(f"{path}: {len(points)} triangles but {cells} stress values")
    return points, stress
