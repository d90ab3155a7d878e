"""The camera reward: an ArUco marker on the robot, stills before and after each trial.

Reward in pixels = displacement of the marker centroid along the forward direction; also the
Euclidean distance. Pixels become cm by the marker's known side or, better, a floor homography from
four reference points. A marker missing in either frame makes the trial invalid, with a reason.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

DICTIONARY = "DICT_4X4_50"


def _aruco():
    import cv2

    return cv2, cv2.aruco


@dataclass(frozen=True)
class Detection:
    center: np.ndarray  # (2,) px
    corners: np.ndarray  # (4, 2) px, the marker's own order (top-left first)

    @property
    def side_px(self) -> float:
        c = self.corners
        return float(np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))


class MarkerTracker:
    def __init__(self, marker_id: int = 0, dictionary: str = DICTIONARY):
        cv2, aruco = _aruco()
        self.marker_id = marker_id
        self.dictionary = aruco.getPredefinedDictionary(getattr(aruco, dictionary))
        params = aruco.DetectorParameters()
        params.cornerRefinementMethod = aruco.CORNER_REFINE_SUBPIX
        self.detector = aruco.ArucoDetector(self.dictionary, params)

    def detect(self, frame: np.ndarray) -> Detection | None:
        cv2, _ = _aruco()
        gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self.detector.detectMarkers(gray)
        if ids is None:
            return None
        for c, i in zip(corners, ids.ravel()):
            if int(i) == self.marker_id:
                pts = c.reshape(4, 2).astype(float)
                return Detection(pts.mean(axis=0), pts)
        return None


@dataclass(frozen=True)
class Scale:
    """Pixels to floor cm: a homography from four image points to four floor points, or a plain
    factor from the marker's side."""

    homography: np.ndarray | None = None  # (3, 3) image px -> floor cm
    cm_per_px: float | None = None

    @classmethod
    def from_points(cls, image_px: np.ndarray, floor_cm: np.ndarray) -> "Scale":
        cv2, _ = _aruco()
        H = cv2.getPerspectiveTransform(np.asarray(image_px, np.float32), np.asarray(floor_cm, np.float32))
        return cls(homography=H)

    @classmethod
    def from_marker(cls, detection: Detection, side_cm: float) -> "Scale":
        return cls(cm_per_px=side_cm / detection.side_px)

    def to_cm(self, pts_px: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts_px, dtype=float).reshape(-1, 2)
        if self.homography is not None:
            cv2, _ = _aruco()
            return cv2.perspectiveTransform(pts[None].astype(np.float64), self.homography)[0]
        return pts * (self.cm_per_px or 1.0)


@dataclass(frozen=True)
class Measurement:
    valid: bool
    reason: str | None = None
    forward_px: float | None = None
    distance_px: float | None = None
    forward_cm: float | None = None
    distance_cm: float | None = None
    before_px: tuple[float, float] | None = None
    after_px: tuple[float, float] | None = None

    def info(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "valid"}


def measure(tracker: MarkerTracker, before: np.ndarray, after: np.ndarray, forward: np.ndarray,
            scale: Scale | None = None, marker_side_cm: float | None = None) -> Measurement:
    """Displacement of the marker between two frames, along `forward` (a unit vector in image
    coordinates) and in total; in cm through `scale` (or the marker side, if given)."""
    a, b = tracker.detect(before), tracker.detect(after)
    if a is None or b is None:
        which = "before" if a is None else "after"
        return Measurement(False, f"marker {tracker.marker_id} not found in the frame {which} the trial")
    d = b.center - a.center
    f = np.asarray(forward, dtype=float)
    f = f / np.linalg.norm(f)
    fwd_px, dist_px = float(d @ f), float(np.linalg.norm(d))
    if scale is None and marker_side_cm is not None:
        scale = Scale.from_marker(a, marker_side_cm)
    fwd_cm = dist_cm = None
    if scale is not None:
        ca, cb, cf = scale.to_cm(np.stack([a.center, b.center, a.center + f]))
        dc = cb - ca
        fc = (cf - ca) / max(np.linalg.norm(cf - ca), 1e-12)
        fwd_cm, dist_cm = float(dc @ fc), float(np.linalg.norm(dc))
    return Measurement(True, None, fwd_px, dist_px, fwd_cm, dist_cm, (float(a.center[0]), float(a.center[1])),
                       (float(b.center[0]), float(b.center[1])))


class FrameSource(Protocol):
    def still(self) -> np.ndarray: ...
    def close(self) -> None: ...


@dataclass
class Camera:
    """An OpenCV capture device (index) or a file (image or video): `still()` flushes the frames a
    webcam buffers and returns a fresh one."""

    source: int | str
    flush: int = 5
    cap: object = field(init=False, default=None)

    def __post_init__(self) -> None:
        cv2, _ = _aruco()
        src = self.source
        if isinstance(src, str) and src.isdigit():
            src = int(src)
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise OSError(f"camera {self.source!r}: cannot open")
        self._still_image = None
        if isinstance(src, str) and Path(src).suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"):
            ok, frame = self.cap.read()
            if not ok:
                raise OSError(f"camera {self.source!r}: cannot read a frame")
            self._still_image = frame

    def still(self) -> np.ndarray:
        if self._still_image is not None:
            return self._still_image.copy()
        for _ in range(self.flush):
            self.cap.grab()
        ok, frame = self.cap.read()
        if not ok:
            raise OSError(f"camera {self.source!r}: no frame")
        return frame

    def close(self) -> None:
        if self.cap is not None:
            self.cap.release()


def marker_image(marker_id: int, side_px: int, quiet_px: int | None = None, dictionary: str = DICTIONARY) -> np.ndarray:
    """The printable marker with its white quiet zone (uint8, grey)."""
    _, aruco = _aruco()
    img = aruco.generateImageMarker(aruco.getPredefinedDictionary(getattr(aruco, dictionary)), marker_id, side_px)
    q = quiet_px if quiet_px is not None else max(side_px // 4, 4)
    return np.pad(img, q, constant_values=255)


def synthetic_frame(center_px: tuple[float, float], angle_deg: float = 0.0, side_px: float = 80.0,
                    marker_id: int = 0, size: tuple[int, int] = (480, 640), blur: float = 0.0,
                    noise: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """A camera frame (BGR) of a sand-coloured floor with the marker centred at `center_px`,
    rotated by `angle_deg`, its black square `side_px` wide; optional Gaussian blur and noise."""
    cv2, _ = _aruco()
    rng = rng or np.random.default_rng(0)
    h, w = size
    floor = np.full((h, w), 170, np.float32) + rng.normal(0.0, 6.0, (h, w)).astype(np.float32)
    base = 400
    tile = marker_image(marker_id, base).astype(np.float32)
    mask = np.ones_like(tile)
    s = side_px / base
    c = np.array(tile.shape[::-1], dtype=float) / 2.0
    M = cv2.getRotationMatrix2D((float(c[0]), float(c[1])), angle_deg, s)
    M[:, 2] += np.asarray(center_px, dtype=float) - c
    warped = cv2.warpAffine(tile, M, (w, h), flags=cv2.INTER_AREA, borderValue=0)
    m = cv2.warpAffine(mask, M, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
    img = floor * (1 - m) + warped * m
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        img = img + rng.normal(0.0, noise, img.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
