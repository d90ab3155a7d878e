"""Grains for the particle simulation, from measurable properties, and how they are scaled for DEM.

Two scalings make a DEM of a fin in sand tractable on a small machine; both are stated here:
- Coarse-graining: the spheres are larger than the real grains (`CoarseGraining.diameter_mm`). Dry,
  cohesionless, slow granular stress scales with rho g z and friction, not with grain size, as long as
  the intruder is many grains wide; the price is O(d / L) finite-size error and force noise.
- Soft grains: Young's modulus is reduced from the mineral's (quartz ~ 70 GPa) to MPa, which lengthens
  the stable time step (t ~ E^-1/2) by ~100x; bulk quasi-static behaviour is insensitive to it while
  contact overlaps stay small (Lommen, Schott & Lodewijks, Particuology 12:107, 2014). The benchmark
  checks the insensitivity by repeating an intrusion at a stiffer modulus.
Units SI inside (m, kg, s, Pa)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from learning.sim.rft import GENERIC, POPPY_LP, normalised


@dataclass(frozen=True)
class Grains:
    """A granular medium for DEM: the real grains' properties and the RFT table it is compared with."""

    name: str
    diameter_mm: float  # real median grain diameter
    size_classes: tuple[float, ...]  # DEM size classes, as multiples of the median diameter
    class_mass_fractions: tuple[float, ...]  # mass fraction of each class (sums to 1)
    density: float  # grain (solid) density, kg/m^3
    bulk_density: float  # measured bulk density of the bed, kg/m^3 (what the poured DEM bed is checked against)
    friction: float  # grain-grain sliding friction
    wall_friction: float  # grain-intruder (fin, plate) sliding friction
    rolling_friction: float  # EPSD2 rolling-resistance coefficient (grain shape surrogate)
    restitution: float
    poisson: float
    youngs: float  # reduced ("soft-grain") Young's modulus, Pa
    rft_zeta: float  # N/cm^3: the RFT medium's zeta
    rft_coef: tuple[float, ...]  # the RFT medium's normalised 9-term table
    belly_friction: float  # belly (poster-board) friction on this medium: for the displacement estimate

    def __post_init__(self) -> None:
        checks = (("diameter_mm", 1e-3, 50.0), ("density", 100.0, 2e4), ("bulk_density", 50.0, 2e4),
                  ("friction", 0.0, 2.0), ("wall_friction", 0.0, 2.0), ("rolling_friction", 0.0, 1.0),
                  ("restitution", 0.05, 1.0), ("poisson", 0.0, 0.49), ("youngs", 1e4, 1e12))
        for field, lo, hi in checks:
            v = getattr(self, field)
            if not lo <= v <= hi:
                raise ValueError(f"grains {self.name}: {field} = {v!r} must be in [{lo:g}, {hi:g}]")
        if len(self.size_classes) != len(self.class_mass_fractions) or not self.size_classes:
            raise ValueError(f"grains {self.name}: size_classes and class_mass_fractions need one entry each")
        if abs(sum(self.class_mass_fractions) - 1.0) > 1e-9:
            raise ValueError(f"grains {self.name}: class_mass_fractions sum to {sum(self.class_mass_fractions)}, not 1")

    def with_(self, **overrides) -> "Grains":
        return dataclasses.replace(self, **overrides)


_POPPY_COEF, _POPPY_ZETA = normalised(POPPY_LP)

POPPY = Grains(
    name="poppy",
    diameter_mm=1.0,  # "1 mm poppy seeds": Li, Umbanhowar, Komsuoglu, Koditschek & Goldman, PNAS 106:3029 (2009)
    size_classes=(0.9, 1.0, 1.1),  # homogeneous seeds (Luck et al., RSS 2017); +-10 % avoids crystallising
    class_mass_fractions=(0.3, 0.4, 0.3),
    density=930.0,  # bulk 540 kg/m^3 (Luck et al., RSS 2017) / loose packing phi = 0.58 (Li et al. 2009, loosest bed)
    bulk_density=540.0,  # lab poppy bed, 0.54 g/ml (Luck et al., RSS 2017)
    friction=0.45,  # internal friction ~0.46 that Li 2013's zeta(mu) fit gives for zeta_LP = 0.254 N/cm^3
    wall_friction=0.3,  # poster-board on poppy seeds: the belly prior mu_b ~ 0.3 (docs/references.md#media-priors)
    rolling_friction=0.1,  # kidney-shaped seeds: rolling resistance as shape proxy (Wensrich & Katterfeld,
    # Powder Technol. 217:409, 2012); EPSD2 law of Ai, Chen, Rotter & Ooi, Powder Technol. 206:269 (2011)
    restitution=0.5,  # assumed: slow dense flow is insensitive to e (da Cruz et al., PRE 72:021309, 2005)
    poisson=0.3,  # generic solid; the contact law depends on it weakly
    youngs=1e7,  # soft grain: overlap ~1.4 % of d at the RFT stress 2.5 cm deep (see `overlap_fraction`)
    rft_zeta=_POPPY_ZETA,  # loose-packed poppy table of Li, Zhang & Goldman, Science 339:1408 (2013), Table S2
    rft_coef=tuple(_POPPY_COEF),
    belly_friction=0.3,  # prior, docs/references.md#media-priors
)

DESERT = Grains(
    name="desert",
    diameter_mm=0.25,  # median of dune sand 0.2-0.3 mm (Bagnold, The Physics of Blown Sand, 1941)
    size_classes=(1 / 1.3, 1.0, 1.3),  # log-normal, geometric std ~1.3: well-sorted dune sand (Bagnold 1941)
    class_mass_fractions=(0.25, 0.5, 0.25),
    density=2650.0,  # quartz (CRC Handbook of Chemistry and Physics)
    bulk_density=1460.0,  # desert sand 1.46 g/ml (Luck et al., RSS 2017): phi = 0.55
    friction=0.5,  # quartz sand DEM practice for spheres (Coetzee, Powder Technol. 310:104, 2017, review)
    wall_friction=0.5,  # poster-board on sand: the belly prior mu_b ~ 0.4-0.6 (docs/references.md#media-priors)
    rolling_friction=0.3,  # angular grains: rolling resistance as shape proxy (Wensrich & Katterfeld 2012)
    restitution=0.6,  # assumed: slow dense flow is insensitive to e (da Cruz et al. 2005)
    poisson=0.3,
    youngs=8e7,  # soft grain, scaled with the medium's 8x larger stress to keep the overlap of POPPY
    rft_zeta=2.0,  # the simulator's desert prior: rho g (894 mu^3 - 386 mu^2 + 89 mu) at mu = 0.65 (Li, Zhang & Goldman, Science 2013; docs/references.md#media-priors)
    rft_coef=tuple(GENERIC),
    belly_friction=0.5,  # prior 0.4-0.6, docs/references.md#media-priors
)

MEDIA = {"poppy": POPPY, "desert": DESERT}


@dataclass(frozen=True)
class CoarseGraining:
    """The DEM's sphere size: the median diameter of the spheres that stand in for the real grains."""

    diameter_mm: float

    def factor(self, grains: Grains) -> float:
        """How many times larger than the real grains the spheres are."""
        return self.diameter_mm / grains.diameter_mm

    def radii_m(self, grains: Grains) -> np.ndarray:
        return 0.5e-3 * self.diameter_mm * np.asarray(grains.size_classes)


def rayleigh_time(grains: Grains, radius_m: float) -> float:
    """Rayleigh wave transit time across a grain of `radius_m` (s): the DEM stability scale for Hertz
    contacts (Li, Xu & Thornton, Powder Technol. 160:219, 2005)."""
    shear = grains.youngs / (2.0 * (1.0 + grains.poisson))
    return float(np.pi * radius_m * np.sqrt(grains.density / shear) / (0.1631 * grains.poisson + 0.8766))


def timestep(grains: Grains, scale: CoarseGraining, fraction: float = 0.2) -> float:
    """A stable step: `fraction` of the Rayleigh time of the smallest sphere (0.1-0.3 is DEM practice)."""
    return fraction * rayleigh_time(grains, float(scale.radii_m(grains).min()))


def overlap_fraction(grains: Grains, stress_pa: float) -> float:
    """Hertz overlap / diameter of two equal spheres that carry stress_pa over a diameter squared:
    F = sigma d^2 = (4/3) E* sqrt(R*) delta^1.5 with E* = E / (2 (1 - nu^2)), R* = d / 4."""
    return float((3.0 * (1.0 - grains.poisson**2) * stress_pa / grains.youngs) ** (2.0 / 3.0))
