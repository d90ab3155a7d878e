"""Granular media: poppy seeds (the lab bed) and desert sand, from the priors of granular-rft.md.
Every parameter is overridable; randomness comes only from the rollout's rng."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from learning.sim.rft import GENERIC, POPPY_LP, normalised

_POPPY, ZETA_POPPY_LP = normalised(POPPY_LP)


@dataclass(frozen=True)
class Medium:
    name: str
    zeta: float  # N/cm^3: alpha_z of a horizontal plate pushed straight down, per cm of depth
    coef: tuple[float, ...]  # normalised 9-term RFT fit
    belly_mu: float  # Coulomb friction of the belly on the surface
    eps_rel: float = 0.25  # force regulariser: a fraction of each sub-step's largest fin displacement
    eps_floor_cm: float = 1e-6  # lower bound of the regulariser
    kappa: float = 0.0  # disturbed-ground weakening zeta_eff = zeta (1 - kappa D), kappa <= 0.45
    zeta_cv: float = 0.0  # coefficient of variation of a log-normal zeta field
    corr_cm: float = 5.0  # correlation length of the fields
    surface_std_cm: float = 0.0  # surface height noise
    day_factor: float = 1.0  # per-day (moisture) multiplier of zeta

    def __post_init__(self) -> None:
        for name, lo, hi in (("zeta", 1e-6, 100.0), ("belly_mu", 0.0, 3.0), ("eps_rel", 1e-4, 10.0),
                             ("kappa", 0.0, 0.45), ("zeta_cv", 0.0, 2.0), ("corr_cm", 0.1, 1e3),
                             ("surface_std_cm", 0.0, 5.0), ("day_factor", 0.1, 10.0), ("eps_floor_cm", 0.0, 1.0)):
            v = getattr(self, name)
            if not (lo <= v <= hi):
                raise ValueError(f"medium {self.name}: {name} = {v!r} must be in [{lo:g}, {hi:g}]")

    @property
    def heterogeneous(self) -> bool:
        return self.zeta_cv > 0 or self.surface_std_cm > 0

    def with_(self, **overrides) -> "Medium":
        known = {f.name for f in dataclasses.fields(self)}
        bad = set(overrides) - known
        if bad:
            raise ValueError(f"medium {self.name}: unknown parameter(s) {', '.join(sorted(bad))}; "
                             f"known: {', '.join(sorted(known - {'name', 'coef'}))}")
        return dataclasses.replace(self, **overrides)


# Priors (granular-rft.md): loose-packed lab poppy seeds, zeta_LP = 0.254 N/cm^3, belly mu ~0.3;
# desert sand zeta = rho g (894 mu^3 - 386 mu^2 + 89 mu) ~ 2.0 N/cm^3 at mu = 0.65, belly mu ~0.5,
# log-normal zeta field CV 0.3 with 5 cm correlation, surface noise 0.3 cm, moisture per field day.
DESERT_DAYS = {"day1": 1.0, "day2": 1.2}  # 0.87 % and 1.59 % moisture: wetter sand is stiffer (prior)

MEDIA = {
    "poppy": Medium("poppy", zeta=ZETA_POPPY_LP, coef=tuple(_POPPY), belly_mu=0.3),
    "desert": Medium("desert", zeta=2.0, coef=tuple(GENERIC), belly_mu=0.5, zeta_cv=0.3, corr_cm=5.0,
                     surface_std_cm=0.3, day_factor=DESERT_DAYS["day1"], kappa=0.2),
}


def medium(name: str, **overrides) -> Medium:
    if name not in MEDIA:
        raise ValueError(f"medium {name!r}: must be one of {', '.join(MEDIA)}")
    return MEDIA[name].with_(**overrides) if overrides else MEDIA[name]


@dataclass(frozen=True)
class Fields:
    """Per-rollout grids of zeta multiplier and surface height on a square arena centred on the start."""

    origin_cm: float  # grid covers [origin, origin + n * cell) in x and y
    cell_cm: float
    zeta: np.ndarray  # (H, n, n) multiplier of medium.zeta
    surface: np.ndarray  # (H, n, n) cm

    def sample(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear values at points xy (H, ..., 2): (zeta multiplier, surface height); points off the
        arena take the value at its edge."""
        H = self.zeta.shape[0]
        shape = xy.shape[:-1]
        pts = np.ascontiguousarray(xy, dtype=float).reshape(H, -1, 2)
        z, s = np.empty(pts.shape[:2]), np.empty(pts.shape[:2])
        _bilinear(self.zeta, self.surface, self.origin_cm, self.cell_cm, pts, z, s)
        return z.reshape(shape), s.reshape(shape)


@njit(cache=True)
def _bilinear(zeta, surface, origin, cell, pts, z_out, s_out):
    H, n = zeta.shape[0], zeta.shape[1]
    for h in prange(H):
        for p in range(pts.shape[1]):
            gx = min(max((pts[h, p, 0] - origin) / cell, 0.0), n - 1.000001)
            gy = min(max((pts[h, p, 1] - origin) / cell, 0.0), n - 1.000001)
            i, j = int(gx), int(gy)
            fx, fy = gx - i, gy - j
            w00, w10, w01, w11 = (1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy
            z_out[h, p] = (zeta[h, i, j] * w00 + zeta[h, i + 1, j] * w10 + zeta[h, i, j + 1] * w01
                           + zeta[h, i + 1, j + 1] * w11)
            s_out[h, p] = (surface[h, i, j] * w00 + surface[h, i + 1, j] * w10 + surface[h, i, j + 1] * w01
                           + surface[h, i + 1, j + 1] * w11)


def smooth_noise(rng: np.random.Generator, H: int, n: int, cell_cm: float, corr_cm: float) -> np.ndarray:
    """Unit-variance Gaussian random fields (H, n, n) with a Gaussian correlation of length corr_cm."""
    white = rng.standard_normal((H, n, n))
    kx, ky = np.meshgrid(np.fft.fftfreq(n, d=cell_cm), np.fft.rfftfreq(n, d=cell_cm), indexing="ij")
    spectrum = np.exp(-((np.pi * corr_cm) ** 2) * (kx**2 + ky**2) / 2.0)
    field = np.fft.irfft2(np.fft.rfft2(white) * spectrum[None], s=(n, n))
    std = field.std(axis=(1, 2), keepdims=True)
    return (field - field.mean(axis=(1, 2), keepdims=True)) / np.maximum(std, 1e-12)


def sample_fields(m: Medium, rng: np.random.Generator, H: int, half_extent_cm: float = 40.0) -> Fields | None:
    """The heterogeneous ground of H rollouts, or None for homogeneous media."""
    if not m.heterogeneous:
        return None
    cell = min(1.0, m.corr_cm / 4.0)
    n = int(np.ceil(2 * half_extent_cm / cell)) + 1
    zeta = np.ones((H, n, n))
    if m.zeta_cv > 0:
        s = np.sqrt(np.log(1.0 + m.zeta_cv**2))
        zeta = np.exp(s * smooth_noise(rng, H, n, cell, m.corr_cm) - s * s / 2.0)
    surface = np.zeros((H, n, n))
    if m.surface_std_cm > 0:
        surface = m.surface_std_cm * smooth_noise(rng, H, n, cell, m.corr_cm)
    return Fields(-half_extent_cm, cell, zeta, surface)
