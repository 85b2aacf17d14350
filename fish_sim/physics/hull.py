"""The hull of the free-swimming fish (model S1): a prolate spheroid with Lamb's added masses.

Pure Python (no rclpy). SI units, REP-103 body axes at the hull's centroid (base_link: x forward
along the body axis, y left, z up); surge u, sway v, yaw rate w.

Hull: a prolate spheroid of length L and diameter D, semi-axes a = L/2, c = D/2. The fish's whole
mass is M (`body_mass`); the fin's mass m is a point at the fin centre, so the hull itself carries
M - m, spread uniformly. The water's inertia (Lamb 1932, section 373; prolate spheroid moving
along and across its axis and turning about a transverse axis), with the eccentricity
e = sqrt(1 - (c/a)^2) [-]:
    alpha0 = 2*(1 - e^2)/e^3 * (atanh(e) - e),  beta0 = 1/e^2 - (1 - e^2)/e^3 * atanh(e)
    k1 = alpha0/(2 - alpha0), k2 = beta0/(2 - beta0),
    k' = e^4*(beta0 - alpha0) / ((2 - e^2)*(2*e^2 - (2 - e^2)*(beta0 - alpha0)))
(atanh(e) = l/2 with l = ln((1 + e)/(1 - e))). Sphere limit e -> 0: k1 = k2 = 1/2, k' = 0.
The masses of the equations of motion, with m_w = rho*(pi/6)*L*D^2 the displaced water [kg] and
g = (a^2 + c^2)/5 [m^2] the moment of inertia per mass of a uniform spheroid about a transverse
axis:
    m11 = M + k1*m_w,  m22 = M + k2*m_w  [kg],  J_h = (M - m)*g + k'*m_w*g  [kg*m^2]
Quadratic drag, opposing each velocity:
    X_h = -d_x*u*|u|, Y_h = -d_y*v*|v|, N_h = -d_w*w*|w|  with
    d_x = rho*C_x*(pi*D^2/4)/2 [kg/m] (frontal area), d_y = rho*C_y*L*D/2 [kg/m] (plan area),
    d_w = rho*C_y*D*L^4/64 [kg*m^2] (the sway drag strip by strip: the integral over the length
    of (1/2)*rho*C_y*D*|w*s|*(w*s)*s ds, s from -L/2 to L/2).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace

from fish_sim.physics.fin import FinParameters

#: Below this eccentricity alpha0 and beta0 come from their series in e^2: the closed forms
#: lose ~eps/e^2 to cancellation (atanh(e) - e = e^3/3 + ...), the series is exact to rounding.
SERIES_ECCENTRICITY = 0.1

HULL_FIELDS = ('body_length', 'body_diameter', 'body_mass', 'body_drag_coefficient_surge',
               'body_drag_coefficient_sway')
FIN_FIELDS = tuple(f.name for f in fields(FinParameters))


def _lamb_integrals(e: float) -> tuple[float, float]:
    """(alpha0, beta0) [-] of a prolate spheroid of eccentricity 0 <= e < 1 (Lamb, section 373).

    For small e the series: atanh(e) - e = sum e^(2n+1)/(2n+1) and
    e - (1 - e^2)*atanh(e) = -sum e^(2n+1)*(1/(2n+1) - 1/(2n-1)), n >= 1.
    """
    if e >= SERIES_ECCENTRICITY:
        atanh = math.atanh(e)  # = l/2, l = ln((1 + e)/(1 - e))
        alpha0 = 2.0 * (1.0 - e * e) / e ** 3 * (atanh - e)
        beta0 = 1.0 / (e * e) - (1.0 - e * e) / (2.0 * e ** 3) * (2.0 * atanh)
        return alpha0, beta0
    tail, lateral = 0.0, 0.0  # (atanh(e) - e)/e^3, (e - (1 - e^2)*atanh(e))/e^3
    power = 1.0  # e^(2n - 2)
    for n in range(1, 40):
        tail += power / (2 * n + 1)
        lateral += power * (1.0 / (2 * n - 1) - 1.0 / (2 * n + 1))
        power *= e * e
        if power < 1e-18:
            break
    return 2.0 * (1.0 - e * e) * tail, lateral


def lamb_coefficients(eccentricity: float) -> tuple[float, float, float]:
    """Lamb's added-mass coefficients (k1, k2, k') [-] of a prolate spheroid, 0 <= e < 1.

    k1: surge (along the axis), k2: sway (across it), k': yaw (about a transverse axis); each
    times the displaced mass (times g for k'). The sphere (e = 0) gives (1/2, 1/2, 0).
    """
    e = float(eccentricity)
    if not 0.0 <= e < 1.0:
        raise ValueError(f'eccentricity must be in [0, 1), got {eccentricity!r}')
    alpha0, beta0 = _lamb_integrals(e)
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    if e == 0.0:
        return k1, k2, 0.0
    difference = beta0 - alpha0
    e2 = e * e
    k_prime = e2 * e2 * difference / ((2.0 - e2) * (2.0 * e2 - (2.0 - e2) * difference))
    return k1, k2, k_prime


def _check_positive(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a number, got {value!r}')
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')


@dataclass(frozen=True)
class HullParameters:
    """The hull's five parameters (model S1 defaults) and the fin it carries.

    The fin (FinParameters) is part of the hull's parameters as in DynamicParameters: the water's
    added mass needs its rho (`water_density`), and J_h and the check M > m its mass m. Every
    number must be finite and > 0, D < L (a prolate spheroid) and M > m (ValueError otherwise).
    """

    body_length: float = 0.25  # L [m], nose to tail of the hull (without peduncle and fin)
    body_diameter: float = 0.08  # D [m], < L
    body_mass: float = 0.84  # M [kg], the whole fish (fin included; 0.84 ~ neutrally buoyant)
    body_drag_coefficient_surge: float = 0.3  # C_x [-], on the frontal area pi*D^2/4
    body_drag_coefficient_sway: float = 1.0  # C_y [-], on the plan area L*D
    fin: FinParameters = field(default_factory=FinParameters)

    def __post_init__(self) -> None:
        for name in HULL_FIELDS:
            _check_positive(name, getattr(self, name))
        if not isinstance(self.fin, FinParameters):
            raise ValueError(f'fin must be a FinParameters, got {self.fin!r}')
        if self.body_diameter >= self.body_length:
            raise ValueError(f'body_diameter ({self.body_diameter!r} m) must be < body_length '
                             f'({self.body_length!r} m): the hull is a prolate spheroid')
        if self.body_mass <= self.fin.fin_mass:
            raise ValueError(f'body_mass ({self.body_mass!r} kg) must be > fin_mass '
                             f'({self.fin.fin_mass!r} kg): M is the whole fish, fin included')

    @classmethod
    def from_values(cls, **values: float) -> HullParameters:
        """From flat names (the sim_node parameter names): the five hull names and any of
        FinParameters' fields (the others keep their defaults)."""
        unknown = set(values) - set(HULL_FIELDS) - set(FIN_FIELDS)
        if unknown:
            raise ValueError(f'unknown parameter(s): {", ".join(sorted(unknown))}')
        fin = FinParameters(**{name: values[name] for name in FIN_FIELDS if name in values})
        return cls(**{name: values[name] for name in HULL_FIELDS if name in values}, fin=fin)

    def as_dict(self) -> dict[str, float]:
        """Flat names -> values (hull and fin), the inverse of `from_values`."""
        values = {name: getattr(self, name) for name in HULL_FIELDS}
        values.update({name: getattr(self.fin, name) for name in FIN_FIELDS})
        return values

    def with_fin(self, fin: FinParameters) -> HullParameters:
        """The same hull carrying `fin` (validated again: M > m)."""
        return replace(self, fin=fin)

    @property
    def eccentricity(self) -> float:
        """e = sqrt(1 - (c/a)^2) = sqrt(1 - (D/L)^2) [-] of the meridian ellipse."""
        return math.sqrt(1.0 - (self.body_diameter / self.body_length) ** 2)

    @property
    def added_mass_coefficients(self) -> tuple[float, float, float]:
        """Lamb's (k1, k2, k') [-]: surge, sway, yaw (module docstring)."""
        return lamb_coefficients(self.eccentricity)

    @property
    def k1(self) -> float:
        return self.added_mass_coefficients[0]

    @property
    def k2(self) -> float:
        return self.added_mass_coefficients[1]

    @property
    def k_prime(self) -> float:
        return self.added_mass_coefficients[2]

    @property
    def displaced_mass(self) -> float:
        """m_w = rho*(pi/6)*L*D^2 [kg], the water the spheroid displaces."""
        return self.fin.water_density * math.pi / 6.0 * self.body_length * self.body_diameter ** 2

    @property
    def gyration(self) -> float:
        """g = (a^2 + c^2)/5 [m^2]: a uniform spheroid's transverse moment of inertia per mass."""
        return (0.25 * self.body_length ** 2 + 0.25 * self.body_diameter ** 2) / 5.0

    @property
    def m11(self) -> float:
        """m11 = M + k1*m_w [kg]: surge mass, the fin's point mass and the water included."""
        return self.body_mass + self.k1 * self.displaced_mass

    @property
    def m22(self) -> float:
        """m22 = M + k2*m_w [kg]: sway mass."""
        return self.body_mass + self.k2 * self.displaced_mass

    @property
    def J_h(self) -> float:  # noqa: N802 (the model's symbol)
        """J_h = (M - m)*g + k'*m_w*g [kg*m^2]: the hull's and its water's yaw inertia about the
        centroid (the fin's point mass adds m*|p|^2 in the equations of motion)."""
        return ((self.body_mass - self.fin.fin_mass) + self.k_prime * self.displaced_mass) \
            * self.gyration

    @property
    def d_x(self) -> float:
        """d_x = rho*C_x*(pi*D^2/4)/2 [kg/m]: X_h = -d_x*u*|u|."""
        frontal_area = 0.25 * math.pi * self.body_diameter ** 2
        return 0.5 * self.fin.water_density * self.body_drag_coefficient_surge * frontal_area

    @property
    def d_y(self) -> float:
        """d_y = rho*C_y*L*D/2 [kg/m]: Y_h = -d_y*v*|v|."""
        return 0.5 * self.fin.water_density * self.body_drag_coefficient_sway \
            * self.body_length * self.body_diameter

    @property
    def d_w(self) -> float:
        """d_w = rho*C_y*D*L^4/64 [kg*m^2]: N_h = -d_w*w*|w| (strip theory of the sway drag)."""
        return self.fin.water_density * self.body_drag_coefficient_sway * self.body_diameter \
            * self.body_length ** 4 / 64.0

    @property
    def joint_position(self) -> float:
        """x_j = -L/2 [m]: the peduncle joint on the body axis, at the rear of the hull."""
        return -0.5 * self.body_length


def hull_drag(d_x: float, d_y: float, d_w: float, u, v, w):
    """(X_h [N], Y_h [N], N_h [N*m]) = (-d_x*u|u|, -d_y*v|v|, -d_w*w|w|); floats or arrays."""
    return -d_x * u * abs(u), -d_y * v * abs(v), -d_w * w * abs(w)
