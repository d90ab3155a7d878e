"""An animation of the simulated crawl: one rollout of a learned policy, seen from above, as an SVG
animation (SMIL, no script, no network). The body path comes from the simulator (`SimResult.path`,
through the environment's `last` result); the belly and fin outlines from the design's morphology,
placed by the simulator's own kinematic chain (learning.sim.kinematics), the right limb the mirror image of the
left."""

from __future__ import annotations

import hashlib
import html
from dataclasses import dataclass

import numpy as np

from learning.envs import make
from learning.protocol import last_result
from learning.policy import PeriodicPolicy
from learning.sim.kinematics import SIDES, arm_points, fin_points
from learning.sim.morphology import Morphology

MM_TO_CM = 0.1
MAX_FRAMES = 120  # frames of an animation at most: the sub-steps sampled evenly, the first and last kept
HEADING_CM = 4.0  # length of the heading arrows


@dataclass(frozen=True)
class Crawl:
    path: np.ndarray  # (F, 3) body x, y (cm), yaw (rad) per frame
    q: np.ndarray  # (F, 4) joint angles (rad) per frame
    seconds: float  # duration of the rollout
    reward_cm: float


def simulate_crawl(
    morphology: Morphology, env_name: str, policy: PeriodicPolicy, theta: np.ndarray, seed_text: str
) -> Crawl:
    """One rollout of theta (4, J) in a simulator environment; the ground is drawn from seed_text."""
    env = make(env_name, morphology)
    q = policy.trajectories(np.asarray(theta, dtype=float)[None])
    rng = np.random.default_rng(int(hashlib.sha256(seed_text.encode()).hexdigest()[:15], 16))
    out = env.rollout(q, rng)
    path = np.asarray(last_result(env).path[0], dtype=float)
    loop = np.vstack([q[0], q[0][:1]])  # the closed cycle, sampled at the simulator's sub-steps
    s = np.linspace(0.0, len(q[0]), len(path))
    angles = np.column_stack([np.interp(s, np.arange(len(loop)), loop[:, j]) for j in range(4)])
    return Crawl(path, angles, len(q[0]) * float(env.dt), float(out.rewards[0]))


def limbs(m: Morphology, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(arm (F, 2, 3): shoulder to fin joint, fin outline (F, P, 3)) of the left and the right limb in
    the body frame (cm) for joint angles q (F, 4), placed by the simulator's kinematics."""
    return [(arm_points(m, q, side) * MM_TO_CM, fin_points(m, q, m.fin_mm, side) * MM_TO_CM) for side in SIDES]


def plate_outlines(m: Morphology) -> tuple[np.ndarray, np.ndarray]:
    """The belly and the apex flap ahead of its hinge, seen from above (P, 2), cm."""
    reach = m.apex_length_mm * np.cos(np.radians(m.apex_upturn_deg))
    half = m.apex_width_mm / 2
    apex = np.array(
        [
            [m.apex_hinge_x_mm, -half],
            [m.apex_hinge_x_mm + reach, -half],
            [m.apex_hinge_x_mm + reach, half],
            [m.apex_hinge_x_mm, half],
        ]
    )
    return np.asarray(m.belly_mm, dtype=float) * MM_TO_CM, apex * MM_TO_CM


def _place(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Body-frame (P, 2) points at a pose (x, y, yaw) in the world (P, 2)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return points @ np.array([[c, s], [-s, c]]) + pose[:2]


def _points(xy: np.ndarray) -> str:
    return " ".join(f"{x:.2f},{-y:.2f}" for x, y in xy)  # SVG y points down


def frame_indices(n: int, most: int = MAX_FRAMES) -> np.ndarray:
    """At most `most` of n frames, evenly spread, the first and the last among them."""
    return np.unique(np.round(np.linspace(0, n - 1, min(n, most))).astype(int))


def _arrow(pose: np.ndarray, colour: str) -> str:
    """A heading arrow from the body's position along its yaw (x forward, y left)."""
    x, y, yaw = pose
    tip = (x + HEADING_CM * np.cos(yaw), y + HEADING_CM * np.sin(yaw))
    return (
        f'<line x1="{x:.2f}" y1="{-y:.2f}" x2="{tip[0]:.2f}" y2="{-tip[1]:.2f}" stroke="{colour}" '
        f'stroke-width="0.35" marker-end="url(#head)"/>'
    )


def crawl_svg(m: Morphology, crawl: Crawl, title: str, colour: str = "#1f77b4") -> str:
    """The animation: the trail of the body, the plate and both fins, looping over at most MAX_FRAMES
    frames; a circle where the body starts, a square where it ends, and its heading at both."""
    keep = frame_indices(len(crawl.path))
    (left_arm, left), (right_arm, right) = limbs(m, crawl.q[keep])
    belly, apex = plate_outlines(m)
    frames = []
    for f, pose in enumerate(crawl.path[keep]):
        frames.append(
            [_place(belly, pose), _place(apex, pose)]
            + [_place(part[f, :, :2], pose) for part in (left_arm, right_arm, left, right)]
        )
    tips = [p[:2] + HEADING_CM * np.array([np.cos(p[2]), np.sin(p[2])]) for p in (crawl.path[0], crawl.path[-1])]
    allpts = np.vstack([p for frame in frames for p in frame] + [np.array(tips)])
    lo, hi = allpts.min(axis=0) - 3.0, allpts.max(axis=0) + 3.0
    box = f"{lo[0]:.1f} {-hi[1]:.1f} {hi[0] - lo[0]:.1f} {hi[1] - lo[1] + 4:.1f}"
    dur = f"{max(crawl.seconds, 0.5):.2f}s"

    def shape(index: int, fill: str, opacity: float, width: float = 0.15, kind: str = "polygon") -> str:
        values = ";".join(_points(frame[index]) for frame in frames)
        return (
            f'<{kind} points="{_points(frames[0][index])}" fill="{fill if kind == "polygon" else "none"}" '
            f'fill-opacity="{opacity}" stroke="{fill}" stroke-width="{width}" stroke-linejoin="round">'
            f'<animate attributeName="points" dur="{dur}" repeatCount="indefinite" values="{values}"/></{kind}>'
        )

    trail = _points(crawl.path[:, :2])
    bar_y = -lo[1] + 2.5
    (x0, y0), (x1, y1) = crawl.path[0, :2], crawl.path[-1, :2]
    marks = (
        '<defs><marker id="head" viewBox="0 0 6 6" refX="5" refY="3" markerWidth="4" markerHeight="4" '
        'orient="auto"><path d="M0,0 L6,3 L0,6 Z" fill="#222"/></marker></defs>'
        f'<circle cx="{x0:.2f}" cy="{-y0:.2f}" r="0.7" fill="#fff" stroke="#222" stroke-width="0.25"/>'
        f'<rect x="{x1 - 0.6:.2f}" y="{-y1 - 0.6:.2f}" width="1.2" height="1.2" fill="#222"/>'
        + _arrow(crawl.path[0], "#222")
        + _arrow(crawl.path[-1], "#222")
        + f'<text x="{x0:.2f}" y="{-y0 + 2.2:.2f}" font-size="1.4" font-family="sans-serif" '
        f'text-anchor="middle">start</text>'
        f'<text x="{x1:.2f}" y="{-y1 + 2.2:.2f}" font-size="1.4" font-family="sans-serif" '
        f'text-anchor="middle">end</text>'
    )
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="{box}" width="640" '
        f'height="{640 * (hi[1] - lo[1] + 4) / (hi[0] - lo[0]):.0f}">'
        f"<title>{html.escape(title)}</title>"
        f'<rect x="{lo[0]:.1f}" y="{-hi[1]:.1f}" width="100%" height="100%" fill="#f7f1e3"/>'
        f'<polyline points="{trail}" fill="none" stroke="#555" stroke-width="0.2" stroke-dasharray="0.6 0.4"/>'
        + shape(0, colour, 0.35)
        + shape(1, colour, 0.2)
        + "".join(shape(i, "#444", 1.0, 0.5, "polyline") for i in (2, 3))
        + "".join(shape(i, colour, 0.9, 0.45) for i in (4, 5))
        + marks
        + f'<line x1="{lo[0] + 1:.1f}" y1="{bar_y:.1f}" x2="{lo[0] + 6:.1f}" y2="{bar_y:.1f}" stroke="#000" '
        f'stroke-width="0.3"/><text x="{lo[0] + 6.5:.1f}" y="{bar_y + 0.5:.1f}" font-size="1.6" '
        f'font-family="sans-serif">5 cm · {crawl.reward_cm:+.1f} cm in {crawl.seconds:.1f} s · '
        f"○ start, ■ end, → heading</text></svg>"
    )
