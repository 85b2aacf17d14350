"""Eq. (1) as a phase-accumulating oscillator whose knobs change without a step in theta.

Pure Python (no rclpy): the controller node samples it on its timer.

theta(t) = theta0(t) + A(t)*sin(psi(t)),  psi(t) = psi(t_a) + 2*pi * integral_{t_a}^{t} f(s) ds

With constant theta0, A, f this is the paper's eq. (1), theta = theta0 + A*sin(2*pi*f*t), with t
counted from the first sample. A change of A, f or theta0 does not jump: the knob moves from its
current value to the new one along a quintic smoothstep S(s) = 6s^5 - 15s^4 + 10s^3 over one
period of the faster of the old and new frequency (at most one cycle). S, S' and S'' are 0/1, 0, 0
at both ends, so theta, theta_dot and theta_ddot stay continuous through any change; and
since psi integrates f, a frequency change keeps the accumulated phase.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


def _smoothstep(s: float) -> tuple[float, float, float, float]:
    """S, dS/ds, d2S/ds2 and integral_0^s S for the quintic smoothstep, s clipped to [0, 1]."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0, s - 0.5  # integral_0^1 S = 1/2
    s2 = s * s
    s3 = s2 * s
    value = s3 * (10.0 + s * (-15.0 + 6.0 * s))
    slope = 30.0 * s2 * (1.0 - s) ** 2
    curvature = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    integral = s2 * s2 * (2.5 + s * (-3.0 + s))
    return value, slope, curvature, integral


@dataclass
class _Ramp:
    """A knob moving from `start` to `end` over [t0, t0 + duration]."""

    start: float
    end: float
    t0: float
    duration: float

    def at(self, t: float) -> tuple[float, float, float]:
        """Value, first and second time derivative at t."""
        if self.duration <= 0.0:
            return self.end, 0.0, 0.0
        s = (t - self.t0) / self.duration
        value, slope, curvature, _ = _smoothstep(s)
        delta = self.end - self.start
        return (self.start + delta * value, delta * slope / self.duration,
                delta * curvature / self.duration**2)

    def integral(self, t_from: float, t_to: float) -> float:
        """integral of the value over [t_from, t_to]."""
        if self.duration <= 0.0:
            return self.end * (t_to - t_from)
        delta = self.end - self.start

        def primitive(t: float) -> float:
            s = (t - self.t0) / self.duration
            if s <= 0.0:
                return self.start * (t - self.t0)
            return self.start * (t - self.t0) + delta * self.duration * _smoothstep(s)[3]

        return primitive(t_to) - primitive(t_from)


class Oscillator:
    """Samples eq. (1) at increasing times [s]; knobs change smoothly (see the module doc)."""

    def __init__(self, amplitude: float, frequency: float, neutral_angle: float) -> None:
        self._amplitude = _Ramp(amplitude, amplitude, 0.0, 0.0)
        self._frequency = _Ramp(frequency, frequency, 0.0, 0.0)
        self._neutral = _Ramp(neutral_angle, neutral_angle, 0.0, 0.0)
        self._anchor_time: float | None = None  # time of the first sample, then of the last
        self._anchor_phase = 0.0  # psi at _anchor_time [rad]

    @property
    def started(self) -> bool:
        return self._anchor_time is not None

    def reset(self) -> None:
        """Start again at phase 0 with the next sample (e.g. after time jumped backwards)."""
        self._anchor_time = None
        self._anchor_phase = 0.0
        for ramp in (self._amplitude, self._frequency, self._neutral):
            ramp.start = ramp.end
            ramp.duration = 0.0

    def set_targets(self, t: float, amplitude: float, frequency: float,
                    neutral_angle: float) -> None:
        """Move the knobs to new values, starting at time t [s]."""
        if not self.started:
            self._amplitude = _Ramp(amplitude, amplitude, t, 0.0)
            self._frequency = _Ramp(frequency, frequency, t, 0.0)
            self._neutral = _Ramp(neutral_angle, neutral_angle, t, 0.0)
            return
        self._advance_phase(t)
        current_frequency = self._frequency.at(t)[0]
        duration = 1.0 / max(current_frequency, frequency)
        self._amplitude = _Ramp(self._amplitude.at(t)[0], amplitude, t, duration)
        self._frequency = _Ramp(current_frequency, frequency, t, duration)
        self._neutral = _Ramp(self._neutral.at(t)[0], neutral_angle, t, duration)

    def _advance_phase(self, t: float) -> None:
        if self._anchor_time is None:
            self._anchor_time = t
            return
        self._anchor_phase += 2.0 * math.pi * self._frequency.integral(self._anchor_time, t)
        # Keep the phase small so that sin() stays exact over long runs.
        self._anchor_phase = math.fmod(self._anchor_phase, 2.0 * math.pi)
        self._anchor_time = t

    def sample(self, t: float) -> tuple[float, float, float]:
        """(theta [rad], theta_dot [rad/s], theta_ddot [rad/s^2]) at time t [s].

        Times must not decrease (raise ValueError otherwise: the caller decides to reset).
        """
        if self._anchor_time is not None and t < self._anchor_time:
            raise ValueError(f'time went backwards ({t} < {self._anchor_time})')
        self._advance_phase(t)
        phase = self._anchor_phase
        amplitude, amplitude_rate, amplitude_accel = self._amplitude.at(t)
        frequency, frequency_rate, _ = self._frequency.at(t)
        neutral, neutral_rate, neutral_accel = self._neutral.at(t)
        omega = 2.0 * math.pi * frequency  # [rad/s]
        omega_rate = 2.0 * math.pi * frequency_rate  # [rad/s^2]
        sin_phase = math.sin(phase)
        cos_phase = math.cos(phase)
        theta = neutral + amplitude * sin_phase  # eq. (1)
        theta_dot = neutral_rate + amplitude_rate * sin_phase + amplitude * omega * cos_phase
        theta_ddot = (neutral_accel + amplitude_accel * sin_phase
                      + 2.0 * amplitude_rate * omega * cos_phase
                      + amplitude * omega_rate * cos_phase
                      - amplitude * omega * omega * sin_phase)
        return theta, theta_dot, theta_ddot
