"""Velocity from sampled position (the device measures position only, by LVDT), batched over N.

Alpha-beta tracker (a steady-state Kalman filter of a constant-velocity model):

    x_pred = x_hat + dt v_hat,   r = y - x_pred,
    x_hat = x_pred + alpha r,    v_hat = v_hat + (beta / dt) r,

with both poles placed at ``rho = exp(-w dt)``, ``w = 2 pi bandwidth_hz``:
``alpha = 1 - rho^2``, ``beta = (1 - rho)^2`` (characteristic polynomial ``(z - rho)^2``, critically
damped). In the continuous limit ``v_hat = w^2 / (s^2 + 2 w s + w^2) v``: unit DC gain, so a ramp's
velocity is tracked with zero steady-state error (the loop is of type 2). A slowly varying velocity
lags by ``dt (alpha / beta - 1/2)`` (exact: the steady state under a constant acceleration),
about ``2 / w - dt / 2`` for w dt << 1.

Lag / noise trade-off at 125 Hz (dt = 8 ms), for white position noise sigma_x per sample (the ratio
is ``sqrt(2 beta^2 / (alpha (4 - 2 alpha - beta))) / dt``):

    bandwidth   velocity lag   velocity noise / sigma_x
      5 Hz        60 ms           7.8 1/s
     10 Hz        28 ms          21.6 1/s   (default)
     20 Hz        13 ms          55.9 1/s
    raw backward difference: lag dt/2 = 4 ms, noise sqrt(2)/dt = 177 1/s

So 10 Hz makes an LVDT noise of 10 um into about 0.2 mm/s of velocity noise, against 1.8 mm/s for
the raw difference, at the cost of 28 ms of lag (the eq. 45 sine has a period of 4 s; a 5 mm step
rises in roughly 0.1-0.2 s). ``bandwidth_hz=None`` gives the raw backward difference.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pam_controller.interfaces import batch_vector, check_batch_size

#: Default tracker bandwidth [Hz] (module docstring).
DEFAULT_BANDWIDTH_HZ = 10.0


def alpha_beta_gains(bandwidth_hz: float, dt_s: float) -> tuple[float, float]:
    """(alpha, beta) of a critically damped alpha-beta tracker with poles at exp(-2 pi f dt)."""
    rho = math.exp(-2.0 * math.pi * bandwidth_hz * dt_s)
    return 1.0 - rho * rho, (1.0 - rho) ** 2


def velocity_noise_gain(alpha: float, beta: float, dt_s: float) -> float:
    """Steady-state std of v_hat per unit std of white position noise [1/s] (alpha-beta filter)."""
    return math.sqrt(2.0 * beta * beta / (alpha * (4.0 - 2.0 * alpha - beta))) / dt_s


def velocity_lag_s(alpha: float, beta: float, dt_s: float) -> float:
    """Steady-state lag [s] of v_hat behind a linearly varying velocity: dt (alpha/beta - 1/2)."""
    return dt_s * (alpha / beta - 0.5)


class VelocityEstimator:
    """N velocity estimators at a fixed sample time ``dt_s`` [s].

    bandwidth_hz: tracker bandwidth [Hz] (None: raw backward difference). Must lie below the
    Nyquist frequency 1 / (2 dt).
    """

    def __init__(self, dt_s: float, n: int = 1,
                 bandwidth_hz: float | None = DEFAULT_BANDWIDTH_HZ) -> None:
        if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s: must be a finite number > 0 s, got {dt_s!r}")
        self.dt_s = float(dt_s)
        self.n = check_batch_size(n)
        if bandwidth_hz is None:
            self.alpha, self.beta = 1.0, 1.0  # x_hat = y, v_hat = (y - y_prev) / dt
        else:
            nyquist = 0.5 / self.dt_s
            if not (isinstance(bandwidth_hz, int | float) and 0.0 < bandwidth_hz < nyquist):
                raise ValueError(f"bandwidth_hz: must lie in (0, {nyquist:g}) Hz (Nyquist), got "
                                 f"{bandwidth_hz!r}")
            self.alpha, self.beta = alpha_beta_gains(float(bandwidth_hz), self.dt_s)
        self.bandwidth_hz = bandwidth_hz
        self.lag_s = velocity_lag_s(self.alpha, self.beta, self.dt_s)
        self.noise_gain_per_s = velocity_noise_gain(self.alpha, self.beta, self.dt_s)
        self.reset()

    def reset(self, position_m: ArrayLike | None = None, velocity_mps: ArrayLike = 0.0) -> None:
        """Restart at ``position_m`` [m] (None: at the first sample) and ``velocity_mps`` [m/s]."""
        self._x = None if position_m is None else batch_vector(position_m, self.n, "position_m")
        self._v = batch_vector(velocity_mps, self.n, "velocity_mps")
        # Sample periods since each row's last used sample (> 1 after refused samples, see
        # update_gated): the next prediction spans them.
        self._age = np.ones(self.n)

    @property
    def velocity(self) -> np.ndarray:
        """The current estimate [m/s], shape (N,)."""
        return self._v.copy()

    @property
    def position(self) -> np.ndarray:
        """The filtered position [m], shape (N,) (NaN before the first sample)."""
        return np.full(self.n, np.nan) if self._x is None else self._x.copy()

    def predicted_position(self) -> np.ndarray:
        """The prediction ``x_hat + age dt v_hat`` [m] for the next sample, shape (N,) (NaN before
        the first sample); ``age`` counts the periods since the row's last used sample."""
        if self._x is None:
            return np.full(self.n, np.nan)
        return self._x + (self._age * self.dt_s) * self._v

    def update_gated(self, position_m: np.ndarray, use: np.ndarray,
                     restart: np.ndarray, restart_velocity_mps=0.0) -> np.ndarray:
        """One sample [m] per row, (N,) float, with per-row decisions (bool (N,)): ``use`` - the
        usual update over the periods since the last used sample; neither - the sample is not used
        and the row's state stays as it is (only its age grows); ``restart`` (wins over ``use``) -
        restart at the sample with v_hat = 0 (no derivative of the jump). Returns v_hat [m/s]."""
        if self._x is None:
            self._x = np.asarray(position_m, dtype=float).copy()
            return self._v.copy()
        span = self._age * self.dt_s
        predicted = self._x + span * self._v
        residual = position_m - predicted
        x = np.where(use, predicted + self.alpha * residual, self._x)
        v = np.where(use, self._v + (self.beta / span) * residual, self._v)
        self._x = np.where(restart, position_m, x)
        self._v = np.where(restart, restart_velocity_mps, v)
        self._age = np.where(use | restart, 1.0, self._age + 1.0)
        return self._v.copy()

    def update(self, position_m: ArrayLike) -> np.ndarray:
        """Take one position sample [m]; returns the velocity estimate [m/s], shape (N,)."""
        y = batch_vector(position_m, self.n, "position_m")
        if self._x is None:
            self._x = y
            return self._v.copy()
        predicted = self._x + self.dt_s * self._v
        residual = y - predicted
        self._x = predicted + self.alpha * residual
        self._v = self._v + (self.beta / self.dt_s) * residual
        return self._v.copy()
