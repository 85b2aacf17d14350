"""Quasi-static thrust model of a single-drive fish with an elastic caudal-fin joint (eqs. 1-9).

Pure Python and numpy: no rclpy here, so the physics is testable without ROS.

Conventions (DESIGN.md section 1, REP-103): SI units; theta and phi are angles about +z
(a positive theta swings the tail toward -y); v and F_D are signed along e_theta, the direction
of increasing theta; F_T is along the body axis, + forward.

Symbols: l peduncle length [m], b fin length (chord) [m], h fin height [m], m fin mass [kg],
rho water density [kg/m^3], C_D drag coefficient [-], k joint stiffness [N*m/rad].
Derived: r = l + b/2 [m] (lever arm to the fin centre), S = b*h [m^2], c = C_D*rho*S/2 [kg/m].

The paper's Table 1 prints k in rad/(N*m); eq. (8) phi = T_k/k and the text ("when k decreases,
the same resistance moment leads a bigger deflection") only make sense for a stiffness, so k is
in N*m/rad here.

Two entry points that agree to 1e-12:
- `fin_state` for one sample, pure `math` (a node callback: a few microseconds);
- `fin_response` for numpy arrays of samples and parameters (time series and grids).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

#: |phi| [rad] above which the paper's small-deformation assumption is not trusted: at 0.35 rad
#: (20 deg) sin(phi) differs from phi by 2 % and cos(phi) from 1 by 6 %. Samples beyond it are
#: flagged, not hidden.
SMALL_DEFLECTION_LIMIT = 0.35

#: Newton stops when the step is below this [rad] (the issue's convergence criterion).
PHI_TOLERANCE = 1e-12

#: Safeguarded Newton on a monotone bracket converges in < 10 steps; bisection alone would
#: need ~60 steps for a 4 rad bracket. 200 is a hard ceiling that is never reached in practice.
MAX_ITERATIONS = 200


class DeflectionError(ArithmeticError):
    """Eq. (8) could not be solved for phi (raised only for non-finite inputs)."""


@dataclass(frozen=True)
class FinParameters:
    """Geometry, fluid and joint of the fin (Table 1 defaults, k of the paper's Figs. 6-8)."""

    peduncle_length: float = 0.1  # l [m]
    fin_length: float = 0.06  # b [m]
    fin_height: float = 0.05  # h [m]
    fin_mass: float = 0.02  # m [kg]
    water_density: float = 1000.0  # rho [kg/m^3]
    drag_coefficient: float = 1.6  # C_D [-]; the paper: 1.5-1.95 for a rectangular plate
    joint_stiffness: float = 0.1  # k [N*m/rad]

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{field.name} must be a number, got {value!r}')
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{field.name} must be finite and > 0, got {value!r}')

    @property
    def lever_arm(self) -> float:
        """r = l + b/2 [m]: joint axis to fin centre; eq. (2) neglects the fin's rotation."""
        return self.peduncle_length + 0.5 * self.fin_length

    @property
    def fin_area(self) -> float:
        """S = b*h [m^2] (eq. 5)."""
        return self.fin_length * self.fin_height

    @property
    def drag_factor(self) -> float:
        """c = C_D*rho*S/2 [kg/m], so that |F_D| = c*v^2*cos(phi) (eq. 5)."""
        return 0.5 * self.drag_coefficient * self.water_density * self.fin_area


class FinState(NamedTuple):
    """Everything eqs. 2-9 give for one sample (fields are floats or numpy arrays)."""

    phi: float  # deflection of the fin joint [rad], eq. (8)
    alpha: float  # fin angle theta + phi [rad], eq. (3)
    velocity: float  # v, fin-centre velocity along e_theta [m/s], eq. (2)
    inertia_force: float  # F_m [N] along e_theta, eq. (4)
    resistance: float  # F_D [N] along e_theta, eq. (5); opposes v
    joint_torque: float  # T_k [N*m] about +z, eq. (7)
    thrust: float  # F_T [N] along +x (forward), eq. (9)
    power: float  # P_D = -F_D*v [W] >= 0, eq. (6) integrand
    drive_torque: float  # tau_drive = -r*(F_m + F_D) [N*m] about +z at the peduncle joint
    large_deflection: bool  # |phi| > SMALL_DEFLECTION_LIMIT
    multiple_roots: bool  # eq. (8) had more than one root; the smallest |phi| was taken


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f'{name} must be finite, got {value!r}')


def peduncle_kinematics(t, amplitude, frequency, neutral_angle=0.0):
    """Eq. (1): theta = theta0 + A*sin(2*pi*f*t) [rad], with its exact derivatives.

    Returns (theta [rad], theta_dot [rad/s], theta_ddot [rad/s^2]); works on floats and on
    broadcastable numpy arrays.
    """
    omega = 2.0 * np.pi * np.asarray(frequency, dtype=float)
    phase = omega * np.asarray(t, dtype=float)
    amplitude = np.asarray(amplitude, dtype=float)
    theta = neutral_angle + amplitude * np.sin(phase)
    theta_dot = amplitude * omega * np.cos(phase)
    theta_ddot = -amplitude * omega**2 * np.sin(phase)
    return theta, theta_dot, theta_ddot


# --- eq. (8), the implicit deflection -----------------------------------------------------------
#
# With F_m = -m*r*theta_ddot (eq. 4) and F_D = -c*v*|v|*cos(phi) (eq. 5), eq. (7) and (8) give
#     k*phi = (b/2)*(F_m + F_D*cos(phi))  <=>  g(phi) = phi - beta + gamma*cos(phi)^2 = 0
# with beta = (b/2k)*F_m [rad] and gamma = (b/2k)*c*v*|v| [rad]. Since cos^2 is in [0, 1], every
# root lies between beta - gamma and beta, and g changes sign across that interval
# (g(beta) = gamma*cos^2(beta), g(beta - gamma) = -gamma*sin^2(beta - gamma)): a bracket always
# exists. g' = 1 - gamma*sin(2*phi) > 0 when |gamma| < 1, so the root is then unique. For
# |gamma| >= 1 (soft joint, fast fin) g can fold and have up to several roots: we split the
# bracket at the critical points of g (sin(2*phi) = 1/gamma) into monotone pieces, find every
# root and take the one of smallest |phi| — the small-deformation branch the paper's model
# assumes, continuous with the stiff-joint limit — and flag the sample.


def _residual(phi: float, beta: float, gamma: float) -> float:
    cos_phi = math.cos(phi)
    return phi - beta + gamma * cos_phi * cos_phi


def _monotone_root(lo: float, hi: float, lo_negative: bool, beta: float, gamma: float,
                   phi: float) -> float:
    """Safeguarded Newton from `phi` on [lo, hi], where g changes sign once (g(lo) < 0 iff
    lo_negative). A step that would leave the bracket bisects instead."""
    for _ in range(MAX_ITERATIONS):
        cos_phi = math.cos(phi)
        g = phi - beta + gamma * cos_phi * cos_phi
        if g == 0.0:
            return phi
        if (g < 0.0) == lo_negative:
            lo = phi
        else:
            hi = phi
        slope = 1.0 - 2.0 * gamma * math.sin(phi) * cos_phi
        step = g / slope if slope != 0.0 else math.inf
        if abs(step) < PHI_TOLERANCE:  # converged on a Newton step: the error is ~step^2
            return phi - step
        candidate = phi - step
        if not lo < candidate < hi:
            candidate = 0.5 * (lo + hi)
            if candidate in (lo, hi):  # the bracket is down to adjacent floats
                return candidate
        phi = candidate
    raise DeflectionError(f'eq. (8) did not converge (beta={beta!r}, gamma={gamma!r})')


def _critical_points(lo: float, hi: float, gamma: float) -> list[float]:
    """Points in (lo, hi) where g' = 1 - gamma*sin(2*phi) = 0 (needs |gamma| >= 1)."""
    base = 0.5 * math.asin(1.0 / gamma)
    points = []
    for first in (base, 0.5 * math.pi - base):
        n = math.ceil((lo - first) / math.pi)
        point = first + n * math.pi
        while point < hi:
            if point > lo:
                points.append(point)
            point += math.pi
    return sorted(points)


def solve_deflection(beta: float, gamma: float) -> tuple[float, bool]:
    """Solve g(phi) = phi - beta + gamma*cos(phi)^2 = 0; returns (phi [rad], multiple_roots)."""
    if not (math.isfinite(beta) and math.isfinite(gamma)):
        raise DeflectionError(f'eq. (8) needs finite inputs (beta={beta!r}, gamma={gamma!r})')
    lo, hi = min(beta, beta - gamma), max(beta, beta - gamma)
    if lo == hi:
        return beta, False
    if abs(gamma) < 1.0:
        # One fixed-point step from phi = beta starts Newton inside the bracket, close to the root.
        cos_beta = math.cos(beta)
        start = beta - gamma * cos_beta * cos_beta
        return _monotone_root(lo, hi, True, beta, gamma, start), False  # g' > 0: g(lo) < 0
    edges = [lo, *_critical_points(lo, hi, gamma), hi]
    values = [_residual(edge, beta, gamma) for edge in edges]
    roots = []
    for a, b, g_a, g_b in zip(edges, edges[1:], values, values[1:]):
        if g_a == 0.0:
            roots.append(a)
        elif (g_a < 0.0) != (g_b < 0.0):
            roots.append(_monotone_root(a, b, g_a < 0.0, beta, gamma, 0.5 * (a + b)))
    if values[-1] == 0.0:
        roots.append(hi)
    if not roots:
        raise DeflectionError(f'eq. (8) has no root in its bracket (beta={beta!r}, gamma={gamma!r})')
    distinct = sorted(set(roots), key=abs)
    return distinct[0], len(distinct) > 1


def fin_state(params: FinParameters, theta: float, theta_dot: float, theta_ddot: float) -> FinState:
    """Eqs. (2)-(9) for one sample, pure `math` (the per-message path of sim_node).

    theta [rad], theta_dot [rad/s], theta_ddot [rad/s^2] of the peduncle (eq. 1 or a command).
    Raises ValueError for a non-finite input.
    """
    _check_finite('theta', theta)
    _check_finite('theta_dot', theta_dot)
    _check_finite('theta_ddot', theta_ddot)
    r = params.lever_arm
    c = params.drag_factor
    half_chord = 0.5 * params.fin_length
    velocity = r * theta_dot  # eq. (2): v = theta_dot*(l + b/2)  [m/s]
    inertia_force = -params.fin_mass * r * theta_ddot  # eq. (4), d'Alembert: F_m = -m*r*theta_ddot [N]
    drag_magnitude = c * velocity * abs(velocity)  # c*v*|v| [N], signed with v
    compliance = half_chord / params.joint_stiffness  # (b/2)/k [rad/N]
    phi, multiple = solve_deflection(compliance * inertia_force, compliance * drag_magnitude)
    cos_phi = math.cos(phi)
    resistance = -drag_magnitude * cos_phi  # eq. (5): F_D = -(1/2)*C_D*rho*S*v*|v|*cos(phi) [N]
    joint_torque = (inertia_force + resistance * cos_phi) * half_chord  # eq. (7) [N*m]
    alpha = theta + phi  # eq. (3) [rad]
    thrust = -drag_magnitude * math.sin(alpha)  # eq. (9): F_T = -(1/2)*C_D*rho*S*v*|v|*sin(alpha) [N]
    power = -resistance * velocity  # eq. (6) integrand: P_D = -F_D*v >= 0 [W]
    drive_torque = -r * (inertia_force + resistance)  # torque the drive applies [N*m]
    return FinState(
        phi=phi,
        alpha=alpha,
        velocity=velocity,
        inertia_force=inertia_force,
        resistance=resistance,
        joint_torque=joint_torque,
        thrust=thrust,
        power=power,
        drive_torque=drive_torque,
        large_deflection=abs(phi) > SMALL_DEFLECTION_LIMIT,
        multiple_roots=multiple,
    )


def _params_arrays(params: FinParameters | dict):
    """Parameters as float arrays; a dict may hold arrays (grids) under FinParameters' names."""
    if isinstance(params, FinParameters):
        return {f.name: np.asarray(getattr(params, f.name), dtype=float) for f in fields(params)}
    defaults = FinParameters()
    unknown = set(params) - {f.name for f in fields(FinParameters)}
    if unknown:
        raise ValueError(f'unknown fin parameter(s): {", ".join(sorted(unknown))}')
    out = {}
    for f in fields(FinParameters):
        value = np.asarray(params.get(f.name, getattr(defaults, f.name)), dtype=float)
        if not np.all(np.isfinite(value)) or np.any(value <= 0.0):
            raise ValueError(f'{f.name} must be finite and > 0 everywhere')
        out[f.name] = value
    return out


def _solve_deflection_vector(beta: np.ndarray, gamma: np.ndarray):
    """Vectorised eq. (8): the same safeguarded Newton as `solve_deflection` where |gamma| < 1
    (g increasing, one root), the scalar solver for the rare folded samples."""
    phi = np.empty_like(beta)
    multiple = np.zeros(beta.shape, dtype=bool)
    folded = np.abs(gamma) >= 1.0
    b, g = beta[~folded], gamma[~folded]
    lo, hi = np.minimum(b, b - g), np.maximum(b, b - g)
    x = b - g * np.cos(b) ** 2
    result = np.where(lo == hi, b, x)
    todo = np.nonzero(lo < hi)[0]
    x, b, g, lo, hi = x[todo], b[todo], g[todo], lo[todo], hi[todo]
    for _ in range(MAX_ITERATIONS):
        if todo.size == 0:
            break
        cos_x = np.cos(x)
        res = x - b + g * cos_x * cos_x
        negative = res < 0.0
        lo = np.where(negative, x, lo)
        hi = np.where(negative, hi, x)
        slope = 1.0 - 2.0 * g * np.sin(x) * cos_x
        step = res / slope  # slope >= 1 - |gamma| > 0 here
        candidate = x - step
        converged = (res == 0.0) | (np.abs(step) < PHI_TOLERANCE)
        midpoint = 0.5 * (lo + hi)
        outside = ~converged & ~((lo < candidate) & (candidate < hi))
        stalled = outside & ((midpoint == lo) | (midpoint == hi))
        candidate = np.where(outside, midpoint, candidate)
        done = converged | stalled
        result[todo[done]] = candidate[done]
        keep = ~done
        todo, x, b, g, lo, hi = todo[keep], candidate[keep], b[keep], g[keep], lo[keep], hi[keep]
    else:
        raise DeflectionError('eq. (8) did not converge for some samples')
    phi[~folded] = result
    for index in zip(*np.nonzero(folded)):
        phi[index], multiple[index] = solve_deflection(float(beta[index]), float(gamma[index]))
    return phi, multiple


def fin_response(params: FinParameters | dict, theta, theta_dot, theta_ddot) -> FinState:
    """Eqs. (2)-(9) on numpy arrays: samples and parameters broadcast together.

    `params` is a FinParameters or a dict of (arrays of) its fields, for grids. Returns a FinState
    whose fields are arrays of the broadcast shape. Agrees with `fin_state` to 1e-12.
    """
    p = _params_arrays(params)
    theta, theta_dot, theta_ddot = (np.asarray(x, dtype=float) for x in (theta, theta_dot, theta_ddot))
    for name, value in (('theta', theta), ('theta_dot', theta_dot), ('theta_ddot', theta_ddot)):
        if not np.all(np.isfinite(value)):
            raise ValueError(f'{name} must be finite everywhere')
    r = p['peduncle_length'] + 0.5 * p['fin_length']
    c = 0.5 * p['drag_coefficient'] * p['water_density'] * p['fin_length'] * p['fin_height']
    half_chord = 0.5 * p['fin_length']
    velocity = r * theta_dot  # eq. (2) [m/s]
    inertia_force = -p['fin_mass'] * r * theta_ddot  # eq. (4) [N]
    drag_magnitude = c * velocity * np.abs(velocity)  # c*v*|v| [N]
    compliance = half_chord / p['joint_stiffness']  # (b/2)/k [rad/N]
    shape = np.broadcast_shapes(theta.shape, velocity.shape, inertia_force.shape, compliance.shape)
    beta = np.broadcast_to(compliance * inertia_force, shape).astype(float)
    gamma = np.broadcast_to(compliance * drag_magnitude, shape).astype(float)
    phi, multiple = _solve_deflection_vector(beta, gamma)
    cos_phi = np.cos(phi)
    resistance = -drag_magnitude * cos_phi  # eq. (5) [N]
    joint_torque = (inertia_force + resistance * cos_phi) * half_chord  # eq. (7) [N*m]
    alpha = theta + phi  # eq. (3) [rad]
    thrust = -drag_magnitude * np.sin(alpha)  # eq. (9) [N]
    power = -resistance * velocity  # eq. (6) integrand [W]
    drive_torque = -r * (inertia_force + resistance)  # [N*m]
    return FinState(
        phi=phi,
        alpha=np.broadcast_to(alpha, shape),
        velocity=np.broadcast_to(velocity, shape),
        inertia_force=np.broadcast_to(inertia_force, shape),
        resistance=np.broadcast_to(resistance, shape),
        joint_torque=np.broadcast_to(joint_torque, shape),
        thrust=np.broadcast_to(thrust, shape),
        power=np.broadcast_to(power, shape),
        drive_torque=np.broadcast_to(drive_torque, shape),
        large_deflection=np.abs(phi) > SMALL_DEFLECTION_LIMIT,
        multiple_roots=multiple,
    )


class CycleStatistics(NamedTuple):
    """The paper's per-cycle figures of merit (Figs. 9-11)."""

    mean_thrust: float  # [N], cycle mean of F_T
    max_resistance: float  # [N], max |F_D|
    mean_power: float  # [W], eq. (6): P_D bar = (1/T) * integral of -F_D*v dt
    max_deflection: float  # [rad], max |phi|
    flagged_samples: int  # samples with |phi| > SMALL_DEFLECTION_LIMIT or several roots


def cycle_statistics(state: FinState, axis: int = -1) -> CycleStatistics:
    """Statistics of samples spaced uniformly over whole cycles, [0, T) (the last axis).

    For a uniform grid over a whole period the sample mean is the rectangle rule of eq. (6)'s
    integral, which is spectrally accurate for periodic signals.
    """
    flagged = np.asarray(state.large_deflection) | np.asarray(state.multiple_roots)
    return CycleStatistics(
        mean_thrust=np.mean(state.thrust, axis=axis),
        max_resistance=np.max(np.abs(state.resistance), axis=axis),
        mean_power=np.mean(state.power, axis=axis),
        max_deflection=np.max(np.abs(state.phi), axis=axis),
        flagged_samples=np.sum(flagged, axis=axis),
    )


def simulate_cycles(
    params: FinParameters | dict,
    amplitude,
    frequency,
    neutral_angle=0.0,
    samples_per_cycle: int = 2000,
    cycles: int = 1,
):
    """Drive eq. (1) over whole cycles on a uniform grid [0, cycles*T); returns (t, theta, state).

    amplitude [rad], frequency [Hz] and parameter fields may be arrays (a grid): the time axis is
    appended last, so `cycle_statistics(state)` reduces over it.
    """
    if samples_per_cycle < 4:
        raise ValueError(f'samples_per_cycle must be >= 4, got {samples_per_cycle!r}')
    amplitude = np.asarray(amplitude, dtype=float)
    frequency = np.asarray(frequency, dtype=float)
    if not np.all(np.isfinite(frequency)) or np.any(frequency <= 0.0):
        raise ValueError('frequency must be finite and > 0')
    if not np.all(np.isfinite(amplitude)):
        raise ValueError('amplitude must be finite')
    n = samples_per_cycle * cycles
    fraction = np.arange(n) / samples_per_cycle  # time in periods
    t = fraction / frequency[..., None]
    theta, theta_dot, theta_ddot = peduncle_kinematics(
        t, amplitude[..., None], frequency[..., None], np.asarray(neutral_angle)[..., None])
    if isinstance(params, dict):
        params = {name: np.asarray(value, dtype=float)[..., None] for name, value in params.items()}
    state = fin_response(params, theta, theta_dot, theta_ddot)
    return t, theta, state
