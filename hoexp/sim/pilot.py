"""The simulated pilot: McRuer precision model with an output response and remnant.

    u = H_pe(s) e - H_px(s) x_p + n                                  (paper Figs. 1a, 2a)
    H_pe = K_pe (T_L s + 1) e^{-s tau_e} H_nm                         (Eq. 12)
    H_px = K_px s e^{-s tau_x} H_nm                                   (Eq. 13)
    H_nm = omega_nm^2 / (s^2 + 2 zeta_nm omega_nm s + omega_nm^2)     (Eq. 14)
    n    = H_n(s) w,  H_n = K_n omega_n^3 / ((s^2 + 2 zeta_n omega_n s + omega_n^2)(s + omega_n))   (Eq. 15)

x_p is what the pilot perceives of the output: the platform's reported motion (after the
washout and the platform delay) in motion conditions, the displayed output in pursuit, and
nothing when K_px = 0. The derivative s x_p is taken from the perceived rate, which the
platform reports and the display integrates, so no numerical differentiation is needed.

The delay counted once: Table 4's tau_x was identified from x to u, so where the pilot
perceives the platform's reported motion (which arrives ``platform.delay_s`` after x is
displayed), the pilot adds only tau_x - delay_s (``path_delay_s``), and the total x -> u delay
of the output response is tau_x, as identified (docs/simulated-pilot.md).

Discretisation: delays exact to the tick with linear interpolation of the fraction; the
rational parts of H_pe and H_px by first-order hold (their inputs are smooth sampled
signals); the remnant filter by zero-order hold driven by unit-variance white noise w[k]
at the tick rate, scaled by K_n (so K_n is specific to that definition of w).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoexp.plan import PilotParameters, Remnant
from hoexp.sim.kernels import pilot_step
from hoexp.sim.lti import DiscreteLTI, FractionalDelay, c2d, tf2ss


def _lti(num, den, dt_s: float, method: str, batch: int, input_gain=None) -> DiscreteLTI:
    a, b, c, d = tf2ss(num, den)
    return DiscreteLTI(*c2d(a, b, c, d, dt_s, method), batch=batch, input_gain=input_gain)


def neuromuscular_den(p: PilotParameters) -> list[float]:
    return [1.0, 2 * p.zeta_nm * p.omega_nm_rad_s, p.omega_nm_rad_s**2]


def remnant_tf(r: Remnant) -> tuple[list[float], list[float]]:
    """Numerator and denominator of H_n / K_n (paper Eq. 15)."""
    w, z = r.omega_n_rad_s, r.zeta_n
    return [w**3], list(np.polymul([1.0, 2 * z * w, w * w], [1.0, w]))


@dataclass
class Perception:
    """What the pilot perceives at tick k (arrays of shape (batch,))."""

    e: np.ndarray
    """Displayed error, deg."""
    x_p_rate: np.ndarray
    """Rate of the perceived output x_p, deg/s (platform rate, displayed output rate, or 0)."""


class SimulatedPilot:
    """McRuer precision-model pilot stepped at the tick rate, for a batch of realizations.

    Parameters
    ----------
    params : PilotParameters
        Table 4 parameters of the condition.
    remnant : Remnant
        Remnant filter settings.
    dt_s : float
        Tick period, s.
    k_n : float or array_like
        Remnant intensity K_n per realization (0 for a noiseless pilot).
    batch : int
        Realizations stepped together.
    seed : int, numpy.random.SeedSequence or sequence of them
        Seed of the remnant noise; one seed per realization (a sequence of length `batch`)
        makes each realization reproducible on its own, whatever batch it is stepped in.
        A single seed for ``batch > 1`` is spawned into one child seed per realization.
    path_delay_s : float
        Delay already in the path from x to the perceived x_p, s, which tau_x includes: the
        pilot's own delay on the output response is ``tau_x_s - path_delay_s`` (>= 0).
    """

    def __init__(
        self,
        params: PilotParameters,
        remnant: Remnant,
        dt_s: float,
        *,
        k_n=0.0,
        batch: int = 1,
        seed=0,
        path_delay_s: float = 0.0,
    ):
        self.params = params
        self.remnant = remnant
        self.dt_s = dt_s
        self.batch = batch
        self.seed = seed
        p = params
        nm = neuromuscular_den(p)
        wnm2 = p.omega_nm_rad_s**2
        self.delay_e = FractionalDelay(p.tau_e_s, dt_s, batch)
        self.error_response = _lti([p.k_pe * p.t_lead_s * wnm2, p.k_pe * wnm2], nm, dt_s, "foh", batch)
        self.has_output_response = p.k_px > 0
        added = p.tau_x_s - path_delay_s
        if added < -1e-12 and p.k_px > 0:
            raise ValueError(f"tau_x_s = {p.tau_x_s} s is shorter than the path delay {path_delay_s} s it includes")
        self.path_delay_s = path_delay_s
        self.delay_x = FractionalDelay(max(added, 0.0), dt_s, batch)
        # K_px s H_nm acting on x_p equals K_px H_nm acting on the perceived rate.
        self.output_response = _lti([p.k_px * wnm2], nm, dt_s, "foh", batch) if self.has_output_response else None
        num, den = remnant_tf(remnant)
        self.k_n = np.broadcast_to(np.asarray(k_n, float), (batch,)).copy()
        self.remnant_filter = _lti(num, den, dt_s, "zoh", batch, input_gain=self.k_n)
        self.reset(seed)

    def reset(self, seed=None) -> None:
        if seed is not None:
            self.seed = seed
        seeds = self.seed
        if isinstance(seeds, (int, np.integer, np.random.SeedSequence)):
            seeds = [seeds] if self.batch == 1 else np.random.SeedSequence(seeds).spawn(self.batch)
        if len(seeds) != self.batch:
            raise ValueError(f"got {len(seeds)} seeds for a batch of {self.batch}")
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._noise = np.empty((0, self.batch))
        self._noise_i = 0
        self._noise_n = 0
        for block in (self.delay_e, self.error_response, self.delay_x, self.output_response, self.remnant_filter):
            if block is not None:
                block.reset()
        # The kernel's view of the blocks: delay heads and whole ticks, and whether H_px is there.
        self._heads = np.array(
            [0, self.delay_e.whole, 0, self.delay_x.whole, int(self.has_output_response)], dtype=np.int64
        )
        self._fracs = np.array([self.delay_e.frac, self.delay_x.frac], float)
        out = self.output_response if self.has_output_response else self.error_response  # unused without H_px
        self._blocks = (
            self.delay_e.buffer,
            self.delay_x.buffer,
            self.error_response._xu,
            self.error_response._m,
            out._xu,
            out._m,
            self.remnant_filter._xu,
            self.remnant_filter._m,
        )
        self._last_out, self._last_row = np.zeros((2, self.batch)), 1

    @property
    def last_remnant(self) -> np.ndarray:
        """The remnant n of the last tick, deg (batch,): a row of that tick's output (zeros after a reset)."""
        return self._last_out[self._last_row]

    def stepped_in(self, out: np.ndarray, row: int) -> None:
        """A compiled whole tick (:class:`hoexp.sim.compiled.CompiledTick`) stepped the pilot;
        ``out[row]`` is its remnant."""
        self._last_out, self._last_row = out, row

    def kernel_args(self) -> tuple:
        """The arrays :func:`~hoexp.sim.kernels.pilot_step` updates in place (after the noise):
        K_n, delay heads, fractions, buffers, the three blocks' ``[x, u]`` and matrices."""
        return (self.k_n, self._heads, self._fracs, *self._blocks)

    def noise_row(self) -> tuple[np.ndarray, int]:
        """This tick's white noise: the block (drawn 4096 ticks at a time, (4096, batch)) and its row."""
        if self._noise_i >= self._noise_n:
            self._noise = np.stack([rng.standard_normal(4096) for rng in self._rngs], axis=1)
            self._noise_n = len(self._noise)
            self._noise_i = 0
        j = self._noise_i
        self._noise_i = j + 1
        return self._noise, j

    def control(self, e, x_p_rate, scale: float = 1.0) -> np.ndarray:
        """(u[k] + n[k]) / `scale` (deg, shape (batch,)) from the perceived error e (deg) and output
        rate (deg/s), float arrays of shape (batch,).

        One compiled call (:func:`hoexp.sim.kernels.pilot_step`); :meth:`step` is ``control`` with
        scale 1, and a stick source passes the stick gain.
        """
        noise, j = self.noise_row()
        out = np.empty((2, self.batch))
        be, bx, xe, me, xo, mo, xr, mr = self._blocks
        pilot_step(
            e, x_p_rate, noise, j, self.k_n, scale, self._heads, self._fracs, be, bx, xe, me, xo, mo, xr, mr, out
        )
        self._last_out, self._last_row = out, 1
        return out[0]

    def step(self, perceived: Perception) -> np.ndarray:
        """Control output u[k] (deg, shape (batch,)) from what is perceived at tick k."""
        b = self.batch
        return self.control(np.asarray(perceived.e, float).reshape(b), np.asarray(perceived.x_p_rate, float).reshape(b))


def for_condition(plan, condition: str, *, k_n=0.0, batch: int = 1, seed=0, subject=None) -> SimulatedPilot:
    """The plan's simulated pilot in `condition` (Table 4 parameters, tau_x counted as the plan says;
    with ``simulated_pilot.subject_spread``, those of `subject`)."""
    sp = plan.simulated_pilot
    params = sp.subject_parameters(condition, plan.seed, subject)
    delay = sp.motion_path_delay_s(plan.conditions[condition], plan.platform)
    if params.k_px > 0 and params.tau_x_s < delay:  # a drawn tau_x never goes below the path's delay
        params = params.model_copy(update={"tau_x_s": delay})
    return SimulatedPilot(
        params,
        sp.remnant,
        plan.timing.dt_s,
        k_n=k_n,
        batch=batch,
        seed=seed,
        path_delay_s=sp.motion_path_delay_s(plan.conditions[condition], plan.platform),
    )
