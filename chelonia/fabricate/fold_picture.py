"""A picture of the fold model: every part's triangles shaded by their facing, drawn with
matplotlib's 3-D axes off screen (Agg), equal scale on all axes."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from chelonia.fabricate.fold_model import FoldModel  # noqa: E402

COLOURS = {
    "laminate": (0.85, 0.72, 0.50),
    "fin": (0.35, 0.60, 0.80),
    "servo": (0.25, 0.25, 0.28),
    "horn": (0.90, 0.45, 0.20),
}
LIGHT = np.array([0.4, -0.5, 0.77])


def _faces(part) -> np.ndarray:
    """The part's picture triangles: its preview (outlines without holes) where it has one."""
    return (part.mesh if part.preview is None else part.preview).triangles


def fold_png(model: FoldModel, title: str, dpi: int = 100) -> bytes:
    """One picture of all parts, seen from the front left and above; one collection so that every
    face is depth-sorted against every other."""
    fig = plt.figure(figsize=(8.0, 5.5), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    tris, colours = [], []
    for part in model.parts:
        tri = _faces(part)
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        shade = 0.45 + 0.55 * np.abs(normals @ (LIGHT / np.linalg.norm(LIGHT)))
        tris.append(tri)
        colours.append(np.clip(np.asarray(COLOURS[part.kind])[None, :] * shade[:, None], 0.0, 1.0))
    tri = np.concatenate(tris)
    ax.add_collection3d(Poly3DCollection(tri, facecolors=np.concatenate(colours), edgecolors="none", linewidths=0))
    lo, hi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
    for set_lim, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi):
        set_lim(a, b)
    ax.set_box_aspect(tuple(hi - lo), zoom=1.2)
    fig.subplots_adjust(0.0, 0.0, 1.0, 0.95)
    ax.view_init(elev=26.0, azim=50.0)
    ax.set_xlabel("x forward (mm)")
    ax.set_ylabel("y left (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(title, fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
