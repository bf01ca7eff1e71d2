"""Experiment plans: the pydantic schema and the YAML loader.

A plan holds every number of an experiment: the conditions (paper Table 1), the forcing
functions (Table 2), the run timing, the controlled element, the subjects' condition orders
(Table 3), the training rule and the simulated pilot (Table 4). The shipped plan
``experiment_plans/roggenkamper2016_yaw.yaml`` is the one source of truth for the paper's
tables; code never repeats them.

:func:`load_plan` (in :mod:`hoexp.plan_loader`, re-exported here) turns any problem into one :class:`hoexp.errors.PlanError` whose message
names the file, the field, the bad value and what is allowed.

Sections with modules of their own: :mod:`hoexp.plan.analysis_settings` (``analysis``; its
names are re-exported here), :mod:`hoexp.plan.quality` (``quality``), :mod:`hoexp.plan.window`
(``display.window``). :mod:`hoexp.plan.fields` holds the strict base model and the bounded
field types the sections share.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AliasChoices, Field, model_validator

from hoexp.errors import PlanError
from hoexp.plan.analysis_settings import MAX_GRID_MODELS, MAX_ORDER, Analysis, AnalysisGrid, Range  # noqa: F401 (re-exported)
from hoexp.plan.design import latin_square_problems, williams_design
from hoexp.plan.fields import FiniteFloat, NonNegFloat, PositiveFloat, SafeName, _Strict
from hoexp.plan.quality import QualityLimits
from hoexp.plan.window import WindowSettings

MAX_SINES = 50
"""Sinusoids per forcing function (the paper uses 10)."""
MAX_RUNS = 50
"""Training or measurement runs per condition (the paper: about 10 in all)."""


class Motion(_Strict):
    """Washout motion filter H_mf(s) = K_mf * s / (s + omega_mf) (paper Eq. 10, Table 1).

    ``k_mf = 0`` means no motion; ``break_frequency_rad_s = 0`` means one-to-one motion.
    """

    k_mf: NonNegFloat = Field(0.0, validation_alias=AliasChoices("k_mf", "gain"))
    """Motion filter gain K_mf, - (plans written before 0.2 call it ``gain``)."""
    break_frequency_rad_s: NonNegFloat | None = None
    """Motion filter break frequency omega_mf, rad/s."""

    @model_validator(mode="after")
    def _needs_break_frequency(self) -> Motion:
        if self.k_mf > 0 and self.break_frequency_rad_s is None:
            raise ValueError("break_frequency_rad_s is required when k_mf > 0 (0 means one-to-one motion)")
        return self

    @property
    def omega_mf_rad_s(self) -> float:
        return self.break_frequency_rad_s or 0.0


class Condition(_Strict):
    """One experimental condition (paper Table 1)."""

    display: Literal["compensatory", "pursuit"]
    motion: Motion = Motion()
    description: str = ""

    @property
    def has_motion(self) -> bool:
        """True if the platform moves in this condition (washout gain K_mf > 0)."""
        return self.motion.k_mf > 0


class Sinusoid(_Strict):
    """One sinusoid A sin(omega t + phi) with omega = n * 2 pi / T_m (paper Eq. 11, Table 2)."""

    n: Annotated[int, Field(ge=1, strict=True)]
    amplitude_deg: PositiveFloat
    phase_rad: FiniteFloat
    omega_rad_s: PositiveFloat | None = None
    """Optional, as tabulated; checked against n * 2 pi / T_m."""


class Forcing(_Strict):
    """The target f_t and disturbance f_d multisines; f_d is given as its effect on the output x."""

    target: Annotated[list[Sinusoid], Field(min_length=1, max_length=MAX_SINES)]
    disturbance: Annotated[list[Sinusoid], Field(min_length=1, max_length=MAX_SINES)]


class Timing(_Strict):
    """Run timing. The forcing-function base period is the measurement window."""

    tick_rate_hz: Annotated[float, Field(ge=10, le=1000, allow_inf_nan=False)] = 100.0
    """Tick rate, Hz (10-1000)."""
    measurement_window_s: Annotated[float, Field(gt=0, le=600, allow_inf_nan=False)] = 81.92
    """Measurement window T_m, s (at most 10 minutes)."""
    run_in_s: Annotated[float, Field(ge=0, le=120, allow_inf_nan=False)] = 8.0
    fade_in_s: Annotated[float, Field(ge=0, le=120, allow_inf_nan=False)] = 0.0
    fade_out_s: Annotated[float, Field(ge=0, le=120, allow_inf_nan=False)] = 0.0

    @model_validator(mode="after")
    def _whole_ticks(self) -> Timing:
        for name in ("measurement_window_s", "run_in_s", "fade_out_s"):
            ticks = getattr(self, name) * self.tick_rate_hz
            if abs(ticks - round(ticks)) > 1e-6:
                raise ValueError(
                    f"{name} = {getattr(self, name)} is not a whole number of ticks at {self.tick_rate_hz} Hz"
                )
        if self.fade_in_s > self.run_in_s:
            raise ValueError(
                f"fade_in_s = {self.fade_in_s} must not exceed run_in_s = {self.run_in_s} "
                "(the measurement window needs the full forcing functions)"
            )
        return self

    @property
    def dt_s(self) -> float:
        return 1.0 / self.tick_rate_hz

    @property
    def n_run_in(self) -> int:
        return round(self.run_in_s * self.tick_rate_hz)

    @property
    def n_window(self) -> int:
        return round(self.measurement_window_s * self.tick_rate_hz)

    @property
    def n_fade_out(self) -> int:
        return round(self.fade_out_s * self.tick_rate_hz)

    @property
    def n_ticks(self) -> int:
        """Ticks in one run: run-in, measurement window, fade-out."""
        return self.n_run_in + self.n_window + self.n_fade_out

    @property
    def omega_m_rad_s(self) -> float:
        """Base frequency omega_m = 2 pi / T_m of the forcing functions."""
        return 2.0 * math.pi / self.measurement_window_s


class ControlledElement(_Strict):
    """Hc(s) = gain_kc / s^2 (paper Eq. 9). The paper gives no Kc; 10 keeps all Table 4 loops stable."""

    gain_kc: PositiveFloat = 10.0


class Stick(_Strict):
    """Sidestick: deflection limit and the gain from deflection (deg) to u (deg)."""

    limit_deg: PositiveFloat = 15.0
    gain: PositiveFloat = 1.0
    dead_zone_deg: NonNegFloat = 0.0


class Actuator(_Strict):
    """Optional second-order actuator dynamics omega^2 / (s^2 + 2 zeta omega s + omega^2)."""

    omega_rad_s: PositiveFloat
    zeta: PositiveFloat


class Platform(_Strict):
    """The motion platform: a pure delay (SIMONA: 30 ms), optional actuator dynamics and limits."""

    delay_s: NonNegFloat = 0.030
    actuator: Actuator | None = None
    yaw_limit_deg: PositiveFloat | None = None
    rate_limit_deg_s: PositiveFloat | None = None
    acc_limit_deg_s2: PositiveFloat | None = None
    silence_timeout_s: PositiveFloat = 0.100


class Design(_Strict):
    """Subjects and their condition orders. Without ``latin_square`` a Williams design is used."""

    subjects: Annotated[list[SafeName], Field(min_length=1, max_length=1000)]
    latin_square: list[list[str]] | None = None


class Training(_Strict):
    """Training until consistent: the RMS error of the last `consistency_runs` training runs
    lies within `max_relative_spread` of their mean ((max - min) / mean), after at least
    `min_runs` and at most `max_runs` runs; then `measurement_runs` measurement runs."""

    min_runs: Annotated[int, Field(ge=0, le=MAX_RUNS, strict=True)] = 2
    max_runs: Annotated[int, Field(ge=0, le=MAX_RUNS, strict=True)] = 8
    consistency_runs: Annotated[int, Field(ge=1, le=MAX_RUNS, strict=True)] = 3
    max_relative_spread: PositiveFloat = 0.10
    measurement_runs: Annotated[int, Field(ge=1, le=MAX_RUNS, strict=True)] = 5

    @model_validator(mode="after")
    def _ordered(self) -> Training:
        if self.max_runs < self.min_runs:
            raise ValueError(f"max_runs = {self.max_runs} must be >= min_runs = {self.min_runs}")
        return self


class SessionBreaks(_Strict):
    """Breaks in a subject's session (the operator console counts them down and journals them).

    Absent from a plan: a break of 5 minutes after every 6 runs (about 10 minutes of tracking
    at the paper's 90 s runs). ``break_every_runs = 0`` means no scheduled breaks."""

    break_every_runs: Annotated[int, Field(ge=0, le=1000, strict=True)] = 6
    """Completed or ended runs between breaks; 0: none scheduled."""
    break_s: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)] = 300.0
    """Length of a break, s (at most an hour)."""


class PilotParameters(_Strict):
    """McRuer precision-model parameters of one condition (paper Eqs. 12-14, Table 4)."""

    k_pe: PositiveFloat
    t_lead_s: NonNegFloat
    tau_e_s: NonNegFloat
    omega_nm_rad_s: PositiveFloat
    zeta_nm: PositiveFloat
    k_px: NonNegFloat = 0.0
    tau_x_s: NonNegFloat = 0.0


class Remnant(_Strict):
    """Remnant filter H_n (paper Eq. 15) and the noise intensity F_n = var(n) / var(u)."""

    omega_n_rad_s: PositiveFloat = 12.7
    zeta_n: PositiveFloat = 0.26
    f_n: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.15


class SimulatedPilot(_Strict):
    remnant: Remnant = Remnant()
    parameters: dict[str, PilotParameters]
    tau_x_includes_motion_delay: bool = True
    """Table 4's tau_x was identified from the controlled-element output x to u, so in a motion
    condition it already contains the motion system's delay (``platform.delay_s``): the pilot
    perceiving the platform's reported motion adds only tau_x - delay_s (default). ``false``
    adds the whole tau_x after the platform path (the behaviour of hoexp <= 0.2; for studies of
    an extra motion-system delay)."""
    subject_spread: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.0
    """Spread between simulated subjects: each subject's parameters are the table's times
    log-normal factors ``exp(subject_spread * z)``, z standard normal, drawn once per subject
    and parameter (the same factor in every condition) from the plan seed and the subject id
    (:meth:`subject_parameters`). 0: every subject is the table's mean operator."""

    def subject_factors(self, plan_seed: int, subject: str) -> dict[str, float]:
        """The log-normal factors of `subject`, one per parameter key (1 without a spread)."""
        import hashlib

        import numpy as np

        keys = list(PilotParameters.model_fields)
        if self.subject_spread == 0:
            return dict.fromkeys(keys, 1.0)
        digest = int.from_bytes(hashlib.sha256(f"subject_spread/{subject}".encode()).digest()[:8], "little")
        z = np.random.default_rng([int(plan_seed), digest]).standard_normal(len(keys))
        return {k: float(np.exp(self.subject_spread * zi)) for k, zi in zip(keys, z)}

    def subject_parameters(self, name: str, plan_seed: int, subject: str | None) -> PilotParameters:
        """The parameters of condition `name` for `subject` (the table's for None or no spread)."""
        p = self.parameters[name]
        if subject is None or self.subject_spread == 0:
            return p
        f = self.subject_factors(plan_seed, subject)
        return PilotParameters(**{k: v * f[k] for k, v in p.model_dump().items()})

    def motion_path_delay_s(self, condition: Condition, platform: Platform) -> float:
        """Delay already in the path from x to what the pilot perceives of it, s (counted in tau_x)."""
        return platform.delay_s if condition.has_motion and self.tau_x_includes_motion_delay else 0.0

    def added_tau_x_s(self, name: str, condition: Condition, platform: Platform) -> float:
        """The delay the pilot itself adds on its output response, s: tau_x minus the path's delay."""
        return self.parameters[name].tau_x_s - self.motion_path_delay_s(condition, platform)


class DisplaySettings(_Strict):
    """Primary flight display scale: the error/target/output indicators span +-full_scale_deg."""

    full_scale_deg: PositiveFloat = 10.0
    window: WindowSettings = WindowSettings()
    """The session display's window (``hoexp display``): full screen, size, monitor, refresh rate."""


class Plan(_Strict):
    """A whole experiment plan."""

    name: SafeName
    description: str = ""
    seed: Annotated[int, Field(ge=0, strict=True)] = 0
    conditions: dict[SafeName, Condition]
    forcing: Forcing
    timing: Timing = Timing()
    controlled_element: ControlledElement = ControlledElement()
    stick: Stick = Stick()
    platform: Platform = Platform()
    design: Design
    training: Training = Training()
    session: SessionBreaks = SessionBreaks()
    simulated_pilot: SimulatedPilot | None = None
    analysis: Analysis = Analysis()
    display: DisplaySettings = DisplaySettings()
    quality: QualityLimits = QualityLimits()
    """Limits of each run's quality verdict (:mod:`hoexp.plan.quality`)."""

    @model_validator(mode="after")
    def _consistent(self) -> Plan:
        if not self.conditions:
            raise ValueError("conditions: at least one condition is needed")
        _check_forcing(self.forcing, self.timing)
        if self.design.latin_square is not None:
            problems = latin_square_problems(self.design.latin_square, list(self.conditions))
            if problems:
                raise ValueError(
                    "design.latin_square is not a Latin square over the conditions "
                    f"{list(self.conditions)}: " + "; ".join(problems)
                )
        if len(set(self.design.subjects)) != len(self.design.subjects):
            raise ValueError("design.subjects lists a subject more than once")
        if self.simulated_pilot is not None:
            missing = [c for c in self.conditions if c not in self.simulated_pilot.parameters]
            if missing:
                raise ValueError(f"simulated_pilot.parameters has no entry for condition(s) {missing}")
            for name, cond in self.conditions.items():
                p = self.simulated_pilot.parameters[name]
                if p.k_px > 0 and self.simulated_pilot.added_tau_x_s(name, cond, self.platform) < -1e-12:
                    raise ValueError(
                        f"simulated_pilot.parameters.{name}.tau_x_s = {p.tau_x_s} s is shorter than the platform "
                        f"path's delay platform.delay_s = {self.platform.delay_s} s, which tau_x (measured from x, "
                        "as in Table 4) includes; lengthen tau_x_s, or set simulated_pilot."
                        "tau_x_includes_motion_delay: false to add tau_x after the platform path"
                    )
        return self

    # -- derived views -------------------------------------------------------------------
    def condition_order(self, subject: str) -> list[str]:
        """The subject's condition order: its row of the Latin square (or Williams design)."""
        if subject not in self.design.subjects:
            raise PlanError(
                f"plan {self.name!r}: subject {subject!r} is not in design.subjects "
                f"(allowed: {', '.join(self.design.subjects)})"
            )
        rows = self.design.latin_square or williams_design(list(self.conditions))
        return list(rows[self.design.subjects.index(subject) % len(rows)])


def _check_forcing(forcing: Forcing, timing: Timing) -> None:
    nyquist = math.pi * timing.tick_rate_hz
    for name, sines in (("target", forcing.target), ("disturbance", forcing.disturbance)):
        ns = [s.n for s in sines]
        if len(set(ns)) != len(ns):
            raise ValueError(f"forcing.{name}: integer multiple n repeated: {sorted(n for n in ns if ns.count(n) > 1)}")
        for i, s in enumerate(sines):
            omega = s.n * timing.omega_m_rad_s
            if omega >= nyquist:
                raise ValueError(
                    f"forcing.{name}[{i}].n = {s.n}: omega = {omega:.3f} rad/s is not below the "
                    f"Nyquist frequency {nyquist:.1f} rad/s of the {timing.tick_rate_hz} Hz tick"
                )
            if s.omega_rad_s is not None and abs(s.omega_rad_s - omega) > 1e-3 + 5e-4:
                raise ValueError(
                    f"forcing.{name}[{i}].omega_rad_s = {s.omega_rad_s} is not n * 2 pi / T_m = "
                    f"{s.n} * 2 pi / {timing.measurement_window_s} = {omega:.4f} rad/s"
                )
    shared = sorted({s.n for s in forcing.target} & {s.n for s in forcing.disturbance})
    if shared:
        raise ValueError(
            f"forcing: target and disturbance share the integer multiple(s) n = {shared}; "
            "each frequency may belong to one forcing function only"
        )
