"""The controlled element Kc/s^2 (paper Eq. 9) and the washout motion filter (Eq. 10).

Both are exact zero-order-hold discretisations: the operator's command is held constant
over each tick, so the sampled responses equal the continuous ones at every tick.
"""

from __future__ import annotations

import numpy as np

from hoexp.sim.lti import DiscreteLTI, zoh_exact


class ControlledElement(DiscreteLTI):
    """Double integrator x'' = Kc v with state (x [deg], x_dot [deg/s]), input v [deg] held.

    Parameters
    ----------
    gain_kc : float
        Controlled-element gain Kc, 1/s^2.
    dt_s : float
        Tick period, s.
    batch : int
        Independent elements stepped together.

    Notes
    -----
    Exact discretisation: x[k+1] = x + dt x_dot + Kc dt^2/2 v,  x_dot[k+1] = x_dot + Kc dt v.
    :meth:`step` returns (x[k], x_dot[k]) and advances the state.
    """

    def __init__(self, gain_kc: float, dt_s: float, batch: int = 1):
        self.gain_kc = float(gain_kc)
        a = np.array([[0.0, 1.0], [0.0, 0.0]])
        b = np.array([[0.0], [gain_kc]])
        ad, bd = zoh_exact(a, b, dt_s)
        super().__init__(ad, bd, np.eye(2), np.zeros((2, 1)), batch=batch)


class Washout(DiscreteLTI):
    """Motion filter H_mf(s) = K_mf s / (s + omega_mf) applied to the yaw angle x.

    The filter is driven by the controlled element's acceleration a = Kc v (held over the
    tick), integrated twice, so that yaw, rate and acceleration of the motion setpoint are
    exact: with the element starting at rest, yaw = H_mf(s) x, rate = s H_mf(s) x and
    acceleration = s^2 H_mf(s) x. ``k_mf = 0`` gives no motion, ``omega_mf_rad_s = 0``
    one-to-one motion (yaw = K_mf x).

    Parameters
    ----------
    k_mf : float
        K_mf, -.
    omega_mf_rad_s : float
        Break frequency omega_mf, rad/s.
    dt_s : float
        Tick period, s.
    batch : int
        Independent filters stepped together.

    Notes
    -----
    States: q = a / (s + omega_mf), yaw m and rate m_dot; m_ddot = K_mf (a - omega_mf q).
    :meth:`step` takes a [deg/s^2] and returns (yaw, rate, acc) at the current tick.
    """

    def __init__(self, k_mf: float, omega_mf_rad_s: float, dt_s: float, batch: int = 1):
        self.k_mf = float(k_mf)
        self.omega_mf_rad_s = float(omega_mf_rad_s)
        k, w = self.k_mf, self.omega_mf_rad_s
        a = np.array([[-w, 0.0, 0.0], [0.0, 0.0, 1.0], [-k * w, 0.0, 0.0]])
        b = np.array([[1.0], [0.0], [k]])
        ad, bd = zoh_exact(a, b, dt_s)
        c = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-k * w, 0.0, 0.0]])
        d = np.array([[0.0], [0.0], [k]])
        super().__init__(ad, bd, c, d, batch=batch)
