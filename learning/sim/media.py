"""Granular media defined by what a lab can measure, and the RFT numbers each mechanism derives from them.

Mechanisms, each with a switch:
- coefficient shape: the lab's poppy seeds use the 9-term fits Li, Zhang & Goldman (Science 339:1408,
  2013, Table S2) give for loose- and close-packed poppy seeds, interpolated by the bed's `packing`
  (0 loose, 1 close); sand uses the generic fit of the same table scaled by
  zeta = rho g (894 mu^3 - 386 mu^2 + 89 mu) (Agarwal, Goldman & Kamrin, PNAS 120:e2214017120, 2023,
  the scaling of their 3-D RFT; used here as a prior for the 2-D zeta, to be calibrated);
- cohesion (`cohesion`): moist sand's capillary cohesion adds a depth-independent resistance c N_c
  (bearing capacity, Prandtl/Reissner N_c = (N_q - 1) cot phi, N_q = e^(pi tan phi) tan^2(45 deg + phi/2);
  Terzaghi's local-shear reduction c* = 2c/3, tan phi* = 2 tan phi / 3 for loose sand, `shear`);
  c = sigma_t tan phi with the pendular tensile strength of Rumpf (1962),
  sigma_t = (1 - n) / n * pi gamma / d, reached at 2 % water and rising in proportion below it
  (Lanzerstorfer, Carpathian J. Earth Environ. Sci. 14:61, 2019: strength "strongly increased" with
  water content up to 2 %, then changed little); stirred ground loses it (capillary bridges break at
  small strain: Cho & Santamarina, J. Geotech. Geoenviron. Eng. 127:84, 2001);
- granular memory (`memory`): ground a fin moved through resists (1 - kappa) as much when it is
  re-entered in a later control step of the same trial, down to the depth the fin reached;
  `reset = "smoothed"` (the lab's arm rakes the bed between trials) or `"as_left"` (a hand reset puts
  the robot back on ground its strokes loosened);
- heterogeneity (`heterogeneity`): a log-normal zeta field and surface-height noise per trial.
The element law's regulariser is `eps_scale` grain diameters per control step. Every number is
overridable; randomness comes only from the rollout's rng.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from learning.sim.rft import GENERIC, POPPY_CP, POPPY_LP

G = 9.81  # m/s^2
WATER_TENSION = 0.072  # N/m, water at 25 C (CRC Handbook of Chemistry and Physics)
FULL_BRIDGES_PCT = 2.0  # water content at which moist sand's strength levels off (Lanzerstorfer 2019)
COEFFICIENTS = ("poppy", "generic")
RESETS = ("smoothed", "as_left")
SHEARS = ("general", "local")


@dataclass(frozen=True)
class Medium:
    name: str
    coefficients: str  # poppy | generic
    grain_mm: float  # median grain diameter
    grain_density: float  # g/cm^3
    bulk_density: float  # g/cm^3, the bed as prepared
    friction: float  # internal friction coefficient mu = tan(phi)
    belly_mu: float  # Coulomb friction of the belly on the surface
    packing: float = 0.0  # poppy: the bed between the loose- (0) and close-packed (1) preparations
    moisture_pct: float = 0.0  # water, % by weight
    shear: str = "general"  # how the bed fails under a plate: general (dense) or local (loose) shear
    kappa: float = 0.0  # stirred ground resists (1 - kappa) as much
    reset: str = "smoothed"
    zeta_cv: float = 0.0  # coefficient of variation of a log-normal zeta field
    corr_cm: float = 5.0  # correlation length of the fields
    surface_std_cm: float = 0.0  # surface height noise
    cohesion: bool = True
    memory: bool = True
    heterogeneity: bool = True
    zeta_factor: float = 1.0  # a calibrated multiplier of zeta (1: the model's own value)
    eps_scale: float = 1.0  # the regulariser, in grain diameters per control step

    def __post_init__(self) -> None:
        for name, options in (("coefficients", COEFFICIENTS), ("reset", RESETS), ("shear", SHEARS)):
            if getattr(self, name) not in options:
                raise ValueError(f"medium {self.name}: {name} = {getattr(self, name)!r}: must be one of "
                                 f"{', '.join(options)}")
        for name in ("cohesion", "memory", "heterogeneity"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"medium {self.name}: {name} = {getattr(self, name)!r}: must be true or false")
        for name, lo, hi in (("grain_mm", 0.01, 20.0), ("grain_density", 0.1, 20.0), ("bulk_density", 0.05, 20.0),
                             ("friction", 0.3, 0.9), ("belly_mu", 0.0, 3.0), ("packing", 0.0, 1.0),
                             ("moisture_pct", 0.0, 100.0), ("kappa", 0.0, 0.45), ("zeta_cv", 0.0, 2.0),
                             ("corr_cm", 0.1, 1e3), ("surface_std_cm", 0.0, 5.0), ("zeta_factor", 1e-3, 1e3),
                             ("eps_scale", 1e-4, 100.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"medium {self.name}: {name} = {v!r}: must be in [{lo:g}, {hi:g}]")
        if self.bulk_density >= self.grain_density:
            raise ValueError(f"medium {self.name}: bulk_density = {self.bulk_density:g}: must be < grain_density = "
                             f"{self.grain_density:g} g/cm^3 (a packing fraction below 1)")

    # derived RFT numbers ------------------------------------------------------------------------
    def table(self) -> np.ndarray:
        """The 9-term fit in N/cm^3."""
        if self.coefficients == "poppy":
            return (POPPY_LP + self.packing * (POPPY_CP - POPPY_LP)) * self.zeta_factor
        mu = self.friction
        zeta = self.bulk_density * 1e3 * G * 1e-6 * (894 * mu**3 - 386 * mu**2 + 89 * mu)  # -> N/cm^3
        return GENERIC * zeta * self.zeta_factor

    @property
    def zeta(self) -> float:
        """N/cm^3: alpha_z of a horizontal plate pushed straight down, per cm of depth."""
        return float(self.table()[:5].sum())

    @property
    def coef(self) -> np.ndarray:
        """The fit normalised so its A and B terms sum to 1."""
        t = self.table()
        return t / t[:5].sum()

    @property
    def memory_kappa(self) -> float:
        return self.kappa if self.memory else 0.0

    @property
    def porosity(self) -> float:
        return 1.0 - self.bulk_density / self.grain_density

    @property
    def cohesion_kpa(self) -> float:
        """Capillary cohesion c (kPa) at the medium's water content; 0 when dry or switched off."""
        if not self.cohesion or self.moisture_pct <= 0:
            return 0.0
        n = self.porosity
        sigma_t = (1.0 - n) / n * math.pi * WATER_TENSION / (self.grain_mm * 1e-3)  # Pa, every contact bridged
        share = min(1.0, self.moisture_pct / FULL_BRIDGES_PCT)
        return share * sigma_t * self.friction / 1e3

    @property
    def cohesion_stress(self) -> float:
        """N/cm^2: the depth-independent resistance c N_c of a horizontal plate pushed down."""
        c, tan_phi = self.cohesion_kpa, self.friction
        if self.shear == "local":
            c, tan_phi = 2.0 * c / 3.0, 2.0 * tan_phi / 3.0
        phi = math.atan(tan_phi)
        nq = math.exp(math.pi * tan_phi) * math.tan(math.pi / 4 + phi / 2) ** 2
        return c * (nq - 1.0) / tan_phi * 0.1  # kPa -> N/cm^2

    @property
    def heterogeneous(self) -> bool:
        return self.heterogeneity and (self.zeta_cv > 0 or self.surface_std_cm > 0)

    @property
    def eps_cm(self) -> float:
        """The element law's regulariser: the displacement per control step below which force fades."""
        return self.eps_scale * self.grain_mm * 0.1

    def with_(self, **overrides) -> "Medium":
        known = {f.name for f in dataclasses.fields(self)}
        bad = set(overrides) - known
        if bad:
            raise ValueError(f"medium {self.name}: unknown parameter(s) {', '.join(sorted(bad))}; "
                             f"known: {', '.join(sorted(known - {'name'}))}")
        return dataclasses.replace(self, **overrides)


# water content by weight on two field days in the desert (Luck et al., RSS 2017)
DESERT_DAYS = {"day1": 0.87, "day2": 1.59}

MEDIA = {
    # poppy seeds, ~1 mm (Li et al., PNAS 106:3029, 2009); the fits' loose-packed bed (air-fluidised);
    # grain density and friction enter nothing but the cohesion of a moist bed, which a dry bed lacks;
    # kappa 0: a fin retracing its stroke in the DEM bed met 0.98 of the impulse, inside the 5.5 % scatter
    # between pours (docs/simulator-validity.md), so no memory is resolved for poppy; bulk density 0.54 g/ml
    # (Luck et al., RSS 2017), grains 0.93 g/cm^3 = 0.54 / loose packing 0.58 (Li et al. 2009), as the DEM's
    "poppy": Medium("poppy", "poppy", grain_mm=1.0, grain_density=0.93, bulk_density=0.54, friction=0.45,
                    belly_mu=0.3, packing=0.0, reset="smoothed"),
    # fine-to-medium quartz sand (Wentworth 1922 class boundary 0.25 mm; quartz 2.65 g/cm^3), the field's
    # bulk density 1.46 g/cm^3 (porosity 0.45: loose, so local shear), mu = tan 33 deg; kappa 0: not
    # measured in sand (the DEM reference retraced strokes in poppy only)
    "desert": Medium("desert", "generic", grain_mm=0.25, grain_density=2.65, bulk_density=1.46, friction=0.65,
                     belly_mu=0.5, moisture_pct=DESERT_DAYS["day1"], shear="local", zeta_cv=0.3, corr_cm=5.0,
                     surface_std_cm=0.3, reset="as_left"),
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
