"""The servo as the simulator sees it: a DC motor on its torque-speed line behind a position controller.

    tau = tau_stall(V) (u(e) - omega / omega_0(V)),   u(e) = clip((|e| - margin) / band, 0, 1) sgn(e)

e is the command minus the joint angle. Stall torque, no-load speed and stall current scale with the
supply voltage V (a DC motor's torque and back-EMF constants are fixed: tau_stall = k_t V / R,
omega_0 = V / k_e; e.g. Hughes & Drury, Electric Motors and Drives, 4th ed., 2013, ch. 3). The joint
is quasi-static (gear-train inertia and friction neglected): it turns only as far as this torque
balances the medium's moment about its axis. The numbers of each servo come from its datasheet, set by
the application when it builds the morphology.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np



@dataclass(frozen=True)
class ServoModel:
    name: str
    stall_torque_nm: float  # at rated_v
    no_load_rad_s: float  # at rated_v
    stall_current_a: float  # at rated_v
    rated_v: float  # the voltage the datasheet numbers are stated at
    supply_v: float  # the robot's supply
    margin_rad: float  # controller dead band: no drive for |e| below it
    band_rad: float  # error beyond the dead band over which the drive ramps to full output
    no_load_current_a: float = 0.0  # the motor's current at no load (its own friction), 0: not stated

    def __post_init__(self) -> None:
        for name in ("stall_torque_nm", "no_load_rad_s", "stall_current_a", "rated_v", "supply_v", "band_rad"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"servo {self.name}: {name} = {v!r} must be a finite number > 0")
        if not (np.isfinite(self.no_load_current_a) and 0 <= self.no_load_current_a < self.stall_current_a):
            raise ValueError(f"servo {self.name}: no_load_current_a = {self.no_load_current_a!r} must be in "
                             f"[0, stall_current_a = {self.stall_current_a})")
        if not (np.isfinite(self.margin_rad) and 0 <= self.margin_rad < 1.0):
            raise ValueError(f"servo {self.name}: margin_rad = {self.margin_rad!r} must be in [0, 1) rad")

    @property
    def factor(self) -> float:
        return self.supply_v / self.rated_v

    @property
    def stall_torque(self) -> float:
        """N m at the supply voltage."""
        return self.stall_torque_nm * self.factor

    @property
    def no_load_speed(self) -> float:
        """rad/s at the supply voltage."""
        return self.no_load_rad_s * self.factor

    @property
    def stall_current(self) -> float:
        """A at the supply voltage."""
        return self.stall_current_a * self.factor

    def duty(self, error: np.ndarray) -> np.ndarray:
        """The controller's output u in [-1, 1] for position errors (rad), without the rounding."""
        e = np.asarray(error, dtype=float)
        return np.sign(e) * np.clip((np.abs(e) - self.margin_rad) / self.band_rad, 0.0, 1.0)

    def torque(self, error: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """N m at the supply voltage for position errors (rad) and joint speeds (rad/s)."""
        return self.stall_torque * (self.duty(error) - np.asarray(speed, dtype=float) / self.no_load_speed)

    def power(self, torque_nm: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """Electrical power (W) drawn from the supply: V u I with the motor current I = I_stall tau / tau_stall
        and the duty u = tau / tau_stall + omega / omega_0 (an ideal PWM bridge; braking returns nothing),
        plus the motor's own friction, V I_0 |omega| / omega_0 (the datasheet's no-load current at the
        no-load speed)."""
        t = np.asarray(torque_nm, dtype=float) / self.stall_torque
        w = np.asarray(speed, dtype=float) / self.no_load_speed
        u = t + w
        return self.supply_v * (self.stall_current * np.maximum(u * t, 0.0) + self.no_load_current_a * np.abs(w))

    def to_json(self) -> dict:
        return asdict(self)
