"""The limb's forward kinematics from Python: the simulator's own compiled chain (learning.sim.kernel.limb_frame,
the frame kernel.limb places every fin element in), so the load check, the crawl animation and the simulator place a fin the same way.

Body frame: x forward, y left, z up. The left limb turns by q_base about `base_axis` through the shoulder, the fin
joint sits at `fin_joint_mm` from the shoulder (base-rotated) and turns by q_fin about `fin_axis`; `fin_frame`
maps fin-frame vectors (span x, chord y, normal z) into the base-rotated frame at zero fin angle
(learning.sim.morphology). The right limb is the mirror image of the left (y -> -y) at its own joint angles.
Joint angles in rad, joint order learning.protocol.JOINTS; lengths in mm throughout.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.sim.kernel import limb_frame
from learning.sim.morphology import Morphology

SIDES = ("left", "right")
MIRROR = {"left": np.array([1.0, 1.0, 1.0]), "right": np.array([1.0, -1.0, 1.0])}  # the right limb: y -> -y


@dataclass(frozen=True)
class LimbFrames:
    """The left chain's frames at F joint-angle pairs, in the body frame (the right limb: mirror y)."""

    rotation: np.ndarray  # (F, 3, 3) fin-frame axes (columns span, chord, normal) = Rb Rf fin_frame
    joint_mm: np.ndarray  # (F, 3) the fin joint's offset from the shoulder, Rb fin_joint_mm
    fin_axis: np.ndarray  # (F, 3) the fin joint's axis, Rb fin_axis (unit)


def limb_geometry(m: Morphology) -> np.ndarray:
    """The kernel's limb geometry (21,): shoulder (3, mm), fin-joint offset (3, mm), unit base and fin axes
    (3 + 3), fin frame (3 x 3 row-major, columns fin x, y, z)."""
    def unit(v):
        v = np.asarray(v, dtype=float)
        return v / np.linalg.norm(v)
    frame = np.asarray(m.fin_frame, dtype=float).T
    return np.ascontiguousarray(np.concatenate([np.asarray(m.shoulder_mm, dtype=float),
                                                np.asarray(m.fin_joint_mm, dtype=float), unit(m.base_axis),
                                                unit(m.fin_axis), frame.ravel()]))


def limb_frames(m: Morphology, q_fin, q_base) -> LimbFrames:
    """The left chain at joint angles q_fin, q_base (F,) rad (scalars broadcast), via kernel.limb_frame."""
    q_fin, q_base = np.broadcast_arrays(np.atleast_1d(np.asarray(q_fin, dtype=float)),
                                        np.atleast_1d(np.asarray(q_base, dtype=float)))
    out = _kernel_frames(m, q_fin, q_base)
    return LimbFrames(out[:, :9].reshape(-1, 3, 3), out[:, 9:12].copy(), out[:, 12:15].copy())


def fin_points(m: Morphology, q: np.ndarray, points_mm: np.ndarray, side: str = "left") -> np.ndarray:
    """Points of the rigid fin (P, 2) mm in the fin frame (span x, chord y) placed in the body frame at joint
    angles q (F, 4) rad: (F, P, 3) mm. kernel.limb's position with no bending,
    p = shoulder + Rb fin_joint + Rb Rf fin_frame (x, y, 0), applied to all points of a frame at once
    (tests/test_kinematics.py holds it to kernel.limb point by point)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    j = SIDES.index(side)
    fr = limb_frames(m, q[:, j], q[:, 2 + j])
    pts = np.asarray(points_mm, dtype=float).reshape(-1, 2)
    out = (np.asarray(m.shoulder_mm, dtype=float)[None, None, :] + fr.joint_mm[:, None, :]
           + np.einsum("fij,pj->fpi", fr.rotation[:, :, :2], pts))
    return out * MIRROR[side]


def arm_points(m: Morphology, q: np.ndarray, side: str = "left") -> np.ndarray:
    """The arm from shoulder to fin joint at joint angles q (F, 4) rad: (F, 2, 3) mm in the body frame."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    j = SIDES.index(side)
    fr = limb_frames(m, q[:, j], q[:, 2 + j])
    shoulder = np.broadcast_to(np.asarray(m.shoulder_mm, dtype=float), fr.joint_mm.shape)
    arm = np.stack([shoulder, shoulder + fr.joint_mm], axis=1)
    return arm * MIRROR[side]


def _kernel_frames(m: Morphology, q_fin: np.ndarray, q_base: np.ndarray) -> np.ndarray:
    """kernel.limb_frame's (F, 15) output, as kernel.limb reads it."""
    geo = limb_geometry(m)
    out = np.empty((len(q_fin), 15))
    rb, rf = np.empty((3, 3)), np.empty((3, 3))
    for f, (qf, qb) in enumerate(zip(q_fin, q_base)):
        limb_frame(geo, float(qf), float(qb), out[f], rb, rf)
    return out
