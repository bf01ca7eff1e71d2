"""Compiled per-tick kernels: one numba call per part of the tick, batch axis kept.

The fast clock, the real-time clock and Monte Carlo all step the same objects
(:class:`~hoexp.sim.tick.TrackingLoop`, :class:`~hoexp.sim.pilot.SimulatedPilot`,
:class:`~hoexp.sim.platform.PlatformModel`); each of their ``step`` methods is one call of a
kernel here instead of a dozen small numpy operations (each costs ~1 us at a batch of one).
Each kernel's per-row code is an inlined function (``_world_row``, ``_pilot_row``,
``_delay_cell``) that :func:`tick_step`, the whole tick in one call
(:class:`hoexp.sim.compiled.CompiledTick`), inlines too: one implementation of the arithmetic.

The arithmetic is that of the numpy code the kernels replace, operation for operation (no
fast-math, no reassociation): an LTI block's product ``[x, u] @ M`` sums its terms in column
order from 0.0 as :func:`hoexp.sim.lti._lti_step` does, a fractional delay interpolates as
:class:`hoexp.sim.lti.FractionalDelay` does, so the results are bit-identical
(``tests/unit/test_tick_kernels.py`` checks every tick field against the numpy reference).
"""

from __future__ import annotations

import numba
import numpy as np

# Rows of the world kernel's output (one fresh array per tick, shape (WORLD_ROWS, batch)).
ROW_E, ROW_X, ROW_X_DOT, ROW_STICK, ROW_U = 0, 1, 2, 3, 4
ROW_SETPOINT = 5
"""Setpoint yaw, rate, acc: rows 5, 6, 7."""
ROW_PLATFORM = 8
"""Platform yaw, rate, acc as reported (the state the tick saw): rows 8, 9, 10."""
ROW_NEXT = 11
"""e, x, x_dot at tick k+1 (the next observation): rows 11, 12, 13."""
WORLD_ROWS = 14

# World parameters (float64 vector).
P_DEAD_ZONE, P_LIMIT, P_GAIN, P_KC = 0, 1, 2, 3
# World counters (int64 vector): ticks with a non-finite stick, longest run of a repeated stick.
C_NONFINITE, C_FROZEN = 0, 1


@numba.njit(cache=True, inline="always")
def _lti_row(xu, i, m, n, u):  # pragma: no cover - compiled
    """The state update of one batch row of :func:`hoexp.sim.lti._lti_step` (a single input u).

    :func:`_lti_outputs` computes the outputs from the same ``[x, u]`` first; a block whose
    outputs are not needed (the controlled element) skips it.
    """
    width = n + 1
    xu[i, n] = u
    r = np.empty(n)
    for j in range(n):
        acc = 0.0
        for q in range(width):
            acc += xu[i, q] * m[q, j]
        r[j] = acc
    for j in range(n):
        xu[i, j] = r[j]


@numba.njit(cache=True, inline="always")
def _lti_outputs(xu, i, m, n, u, y, yrow0, col):  # pragma: no cover - compiled
    """Outputs y = C x + D u of one batch row (before its state update), into y[yrow0 + j, col]."""
    width = n + 1
    xu[i, n] = u
    for j in range(m.shape[1] - n):
        acc = 0.0
        for q in range(width):
            acc += xu[i, q] * m[q, n + j]
        y[yrow0 + j, col] = acc


@numba.njit(cache=True, inline="always")
def _world_row(
    i, s, f_t, d_in, f_t_next, par, count, last_stick, same, wo_xu, wo_m, el_xu, el_m, p_yaw, p_rate, p_acc, out
):  # pragma: no cover - compiled
    """Batch row `i` of :func:`world_step` with the raw stick `s` and the platform state it saw."""
    dz, lim, gain, kc = par[P_DEAD_ZONE], par[P_LIMIT], par[P_GAIN], par[P_KC]
    nw = wo_xu.shape[1] - 1
    ne = el_xu.shape[1] - 1
    if s == last_stick[i]:  # NaN never repeats (as in numpy)
        same[i] += 1
        if same[i] > count[C_FROZEN]:
            count[C_FROZEN] = same[i]
    else:
        same[i] = 0
    last_stick[i] = s
    if not np.isfinite(s):  # a broken input must never reach the dynamics
        count[C_NONFINITE] += 1
        s = 0.0
    if dz > 0:  # np.sign(s) * np.maximum(np.abs(s) - dz, 0.0)
        sign = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        mag = abs(s) - dz
        s = sign * (mag if mag >= 0.0 else 0.0)
    if abs(s) > lim:  # np.minimum(np.maximum(s, -lim), lim) leaves the others as they are
        s = min(max(s, -lim), lim)
    u = gain * s
    v = u + d_in
    x, x_dot = el_xu[i, 0], el_xu[i, 1]
    out[ROW_E, i] = f_t - x
    out[ROW_X, i] = x
    out[ROW_X_DOT, i] = x_dot
    out[ROW_STICK, i] = s
    out[ROW_U, i] = u
    a = kc * v
    _lti_outputs(wo_xu, i, wo_m, nw, a, out, ROW_SETPOINT, i)
    _lti_row(wo_xu, i, wo_m, nw, a)
    _lti_row(el_xu, i, el_m, ne, v)
    out[ROW_PLATFORM, i] = p_yaw
    out[ROW_PLATFORM + 1, i] = p_rate
    out[ROW_PLATFORM + 2, i] = p_acc
    x_next = el_xu[i, 0]
    out[ROW_NEXT, i] = f_t_next - x_next
    out[ROW_NEXT + 1, i] = x_next
    out[ROW_NEXT + 2, i] = el_xu[i, 1]


@numba.njit(cache=True)
def world_step(
    k, stick_in, par, tables, count, last_stick, same, wo_xu, wo_m, el_xu, el_m, platform, out
):  # pragma: no cover - compiled
    """One tick of the world (:meth:`hoexp.sim.tick.TrackingLoop.step`) for every batch row.

    Parameters
    ----------
    k : int
        Tick index.
    stick_in : ndarray (batch,)
        Stick deflection, deg, as the source gave it.
    par : ndarray (4,)
        Dead zone deg, limit deg, stick gain, Kc 1/s^2.
    tables : ndarray (3, n_ticks + 2)
        f_t, f_d, f_d_input per tick, deg (one padding tick at the end).
    count : ndarray (2,) int64
        Ticks with a non-finite stick, longest run of exactly repeated stick values (updated).
    last_stick, same : ndarray (batch,)
        The previous raw stick value and how many ticks it has repeated (updated).
    wo_xu, wo_m, el_xu, el_m : ndarray
        ``[x, u]`` work rows and ``[[A^T, C^T], [B^T, D^T]]`` of the washout and the element.
    platform : ndarray (batch, 3)
        Platform state reported for this tick (copied to the output).
    out : ndarray (WORLD_ROWS, batch)
        Filled with the tick's values (see the ``ROW_*`` constants).
    """
    f_t, d_in, f_t_next = tables[0, k], tables[2, k], tables[0, k + 1]
    for i in range(stick_in.shape[0]):
        _world_row(
            i, stick_in[i], f_t, d_in, f_t_next, par, count, last_stick, same, wo_xu, wo_m, el_xu, el_m,
            platform[i, 0], platform[i, 1], platform[i, 2], out,
        )  # fmt: skip


@numba.njit(cache=True, inline="always")
def _delay(buf, heads, h, frac, i, value):  # pragma: no cover - compiled
    """:meth:`hoexp.sim.lti.FractionalDelay.step` for batch row `i` (the head advances separately)."""
    length = buf.shape[0]
    head = heads[h]
    whole = heads[h + 1]
    buf[head, i] = value
    i0 = (head - whole) % length
    out = buf[i0, i]
    if frac != 0.0:
        out = (1.0 - frac) * out + frac * buf[(i0 - 1) % length, i]
    return out


@numba.njit(cache=True, inline="always")
def _pilot_row(
    i, e, rate, w_unit, k_n, scale, heads, fracs, buf_e, buf_x, xe, me, xo, mo, xr, mr, out, r0
):  # pragma: no cover - compiled
    """Batch row `i` of :func:`pilot_step`: (u + n) / scale into ``out[r0, i]``, n into ``out[r0 + 1, i]``
    (also a scratch row of the output response); returns the former."""
    ne, no, nr = xe.shape[1] - 1, xo.shape[1] - 1, xr.shape[1] - 1
    de = _delay(buf_e, heads, 0, fracs[0], i, e)
    _lti_outputs(xe, i, me, ne, de, out, r0, i)
    _lti_row(xe, i, me, ne, de)
    u = out[r0, i]
    if heads[4] != 0:
        dx = _delay(buf_x, heads, 2, fracs[1], i, rate)
        _lti_outputs(xo, i, mo, no, dx, out, r0 + 1, i)
        _lti_row(xo, i, mo, no, dx)
        u = u - out[r0 + 1, i]
    w = w_unit * k_n
    _lti_outputs(xr, i, mr, nr, w, out, r0 + 1, i)
    _lti_row(xr, i, mr, nr, w)
    n = out[r0 + 1, i]
    out[r0, i] = (u + n) / scale
    return out[r0, i]


@numba.njit(cache=True, inline="always")
def _pilot_advance(heads, buf_e, buf_x):  # pragma: no cover - compiled
    """Advance the heads of the pilot's delays after a tick of every row."""
    heads[0] = (heads[0] + 1) % buf_e.shape[0]
    if heads[4] != 0:
        heads[2] = (heads[2] + 1) % buf_x.shape[0]


@numba.njit(cache=True)
def pilot_step(
    e, rate, noise, j, k_n, scale, heads, fracs, buf_e, buf_x, xe, me, xo, mo, xr, mr, out
):  # pragma: no cover - compiled
    """One tick of the simulated pilot (:meth:`hoexp.sim.pilot.SimulatedPilot.step`) for every batch row.

    Parameters
    ----------
    e, rate : ndarray (batch,)
        Perceived error, deg, and perceived output rate, deg/s.
    noise : ndarray (block, batch)
        Unit-variance white noise; row `j` is this tick's.
    k_n : ndarray (batch,)
        Remnant intensity K_n.
    scale : float
        Divides the output (the stick gain; 1.0 for u itself, an exact identity).
    heads : ndarray (5,) int64
        Head and whole-tick delay of the error delay, the same of the output delay, and 1 if
        the pilot has an output response (heads updated).
    fracs : ndarray (2,)
        Fractional parts of the two delays, ticks.
    buf_e, buf_x : ndarray (length, batch)
        Delay buffers.
    xe, me, xo, mo, xr, mr : ndarray
        ``[x, u]`` rows and matrices of the error response, output response and remnant filter.
    out : ndarray (2, batch)
        Row 0: (u + n) / scale; row 1: the remnant n, deg.
    """
    for i in range(e.shape[0]):
        _pilot_row(
            i, e[i], rate[i], noise[j, i], k_n[i], scale, heads, fracs, buf_e, buf_x, xe, me, xo, mo, xr, mr, out, 0
        )
    _pilot_advance(heads, buf_e, buf_x)


@numba.njit(cache=True)
def delay_rows(buf, heads, frac, value, out):  # pragma: no cover - compiled
    """:meth:`hoexp.sim.lti.FractionalDelay.step` of a (batch, m) signal: the platform's delay.

    Parameters
    ----------
    buf : ndarray (length, batch, m)
        Delay buffer.
    heads : ndarray (2,) int64
        Head (updated) and whole ticks of the delay.
    frac : float
        Fractional part of the delay, ticks.
    value : ndarray (batch, m)
        This tick's sample.
    out : ndarray (batch, m)
        The delayed sample.
    """
    length = buf.shape[0]
    head, whole = heads[0], heads[1]
    i0 = (head - whole) % length
    i1 = (i0 - 1) % length
    for i in range(value.shape[0]):
        for j in range(value.shape[1]):
            out[i, j] = _delay_cell(buf, head, i0, i1, frac, i, j, value[i, j])
    _delay_advance(heads, length)


@numba.njit(cache=True, inline="always")
def _delay_advance(heads, length):  # pragma: no cover - compiled
    """Advance the head of :func:`delay_rows`' buffer after a tick of every row."""
    heads[0] = (heads[0] + 1) % length


@numba.njit(cache=True, inline="always")
def _delay_cell(buf, head, i0, i1, frac, i, j, value):  # pragma: no cover - compiled
    """One cell (row `i`, component `j`) of :func:`delay_rows`: store `value`, return the delayed one."""
    buf[head, i, j] = value
    v = buf[i0, i, j]
    if frac != 0.0:
        v = (1.0 - frac) * v + frac * buf[i1, i, j]
    return v


# Rows of the whole tick's output (:func:`tick_step`, shape (TICK_ROWS, batch)): the world's rows, then these.
ROW_PILOT = WORLD_ROWS
"""The pilot's stick (u + n) / stick gain and its remnant n: rows 14, 15."""
TICK_ROWS = WORLD_ROWS + 2
# Which output rate the pilot perceives (column of the carried state).
RATE_NONE, RATE_X_DOT, RATE_MOTION = -1, 2, 4


@numba.njit(cache=True)
def tick_step(
    k, rate_col, j, noise, k_n, scale, p_heads, fracs, buf_e, buf_x, xe, me, xo, mo, xr, mr,
    par, tables, count, last_stick, same, wo_xu, wo_m, el_xu, el_m, d_buf, d_heads, d_frac, carry, out,
):  # fmt: skip  # pragma: no cover - compiled
    """One whole tick: the pilot (:func:`pilot_step`), the world (:func:`world_step`), the platform's
    delay (:func:`delay_rows`), row by row with the same inlined code, so the same arithmetic.

    `carry` (batch, 6) holds what one tick hands the next: e, x, x_dot of the observation, and the
    platform state as reported (yaw, rate, acc); the pilot perceives ``carry[i, rate_col]`` (none for
    ``RATE_NONE``). `out` (TICK_ROWS, batch) gets the world's rows and the pilot's (``ROW_PILOT``).
    The other arguments are those of the three kernels.
    """
    f_t, d_in, f_t_next = tables[0, k], tables[2, k], tables[0, k + 1]
    length = d_buf.shape[0]
    head, whole = d_heads[0], d_heads[1]
    i0 = (head - whole) % length
    i1 = (i0 - 1) % length
    for i in range(carry.shape[0]):
        rate = carry[i, rate_col] if rate_col >= 0 else 0.0
        s = _pilot_row(
            i, carry[i, 0], rate, noise[j, i], k_n[i], scale, p_heads, fracs, buf_e, buf_x, xe, me, xo, mo, xr, mr,
            out, ROW_PILOT,
        )  # fmt: skip
        _world_row(
            i, s, f_t, d_in, f_t_next, par, count, last_stick, same, wo_xu, wo_m, el_xu, el_m,
            carry[i, 3], carry[i, 4], carry[i, 5], out,
        )  # fmt: skip
        for c in range(3):
            carry[i, 3 + c] = _delay_cell(d_buf, head, i0, i1, d_frac, i, c, out[ROW_SETPOINT + c, i])
            carry[i, c] = out[ROW_NEXT + c, i]
    _pilot_advance(p_heads, buf_e, buf_x)
    _delay_advance(d_heads, length)
