"""The bench controller as compiled code: one 1 kHz tick, and a run on measured signals.

The numba half of :mod:`pipeline.model.control`: ``control.py`` holds the
settings (:class:`~pipeline.model.control.ControllerSettings`, whose
``vector()`` is the ``K`` array read here) and the Python front end
(:func:`~pipeline.model.control.controller_commands`); this module holds the
functions that the solver's kernel calls at every tick of PREDICT mode.
They live in their own file so that ``control.py`` stays plain Python
(importable and editable without touching numba's compiled-code cache,
which is keyed on the compiled sources) while the kernel stays next to its
settings. Sample-campaign/README.md describes the controller.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.model.jit_cache import njit  # numba.njit, cached per model-source hash
from pipeline.model.kernel_args import ControllerState, Reading
from pipeline.model.layout import (
    K_CONV_CYCLES,
    K_DWELL,
    K_EXTRA_CYCLES,
    K_IDLE,
    K_LOWPASS_TAU,
    K_MAX_CYCLES,
    K_TAIL,
    K_TICK,
    K_VAL1_MARGIN,
    K_WAIT_FRAC,
    K_WAIT_TIMEOUT,
    K_WD_MAX_STROKE,
    K_WD_START,
    K_WD_TRAVEL,
    K_WD_WINDOW,
    K_X_EXT,
    K_X_RET,
)

#: controller phases
PH_IDLE, PH_EXTEND, PH_EXT_DWELL, PH_RETRACT, PH_RET_DWELL, PH_STOP = range(6)

#: controller memory (a float array, so one compiled function can carry it)
(
    CS_PHASE,
    CS_CYCLE,
    CS_T_MARK,
    CS_T_STROKE,
    CS_T_STOP,
    CS_LATCHED,
    CS_REACHED,
    CS_LP_PS,
    CS_LP_PT,
) = range(9)
N_CS = 9


@njit(cache=True)
def controller_init(K):
    """Fresh controller memory and the watchdog's position ring buffer (a ControllerState)."""
    cs = np.zeros(N_CS)
    cs[CS_PHASE] = PH_IDLE
    cs[CS_REACHED] = -1.0
    tick = K[K_TICK] if K[K_TICK] > 0.0 else 1e-3
    n_win = int(round(K[K_WD_WINDOW] / tick))  # noqa: RUF046 (numba typing)
    return ControllerState(cs=cs, x_hist=np.zeros(max(n_win, 1) + 1))


@njit(cache=True, nrt=False)
def _end_wait_over(waited, p_drive, setting, K):
    """At an end position: dwell over, and the driving chamber (gauge [Pa]) at its
    fraction of the setting or the wait timed out."""
    return waited >= K[K_DWELL] - 1e-9 and (
        p_drive >= K[K_WAIT_FRAC] * setting or waited >= K[K_WAIT_TIMEOUT] - 1e-9
    )


@njit(cache=True, nrt=False)
def controller_step(k, t, t_prev, reading, state, cmd, K, target):
    """One 1 kHz tick of the bench controller (raw_data/README.md).

    Parameters
    ----------
    k : int
        Tick index (0 at the start of the run).
    t, t_prev : float
        This and the previous tick's time [s].
    reading : Reading
        Measured position [m] and pressures, gauge [Pa] (kernel_args.Reading).
    state : ControllerState
        Controller memory and position ring buffer (:func:`controller_init`), updated.
    cmd : ndarray
        Valve commands val1..3 (1.0 energised), updated.
    K : ndarray
        ControllerSettings vector.
    target : Target
        Supply setting and critical pressure, gauge [Pa], recovery run, and the
        cycles to run (0: the bench's stop rules) (kernel_args.Target).

    Returns
    -------
    bool
        True once the run is over (all valves off and the tail logged).
    """
    cs, x_hist = state.cs, state.x_hist
    x, pa_g, pb_g, ps_g, pt_g = reading.x, reading.pa_g, reading.pb_g, reading.ps_g, reading.pt_g
    setting, p_crit = target.setting, target.p_crit
    recovery, n_cycles = target.recovery, target.n_cycles
    n_win = x_hist.shape[0] - 1
    if k == 0:
        cs[CS_LP_PS] = ps_g
        cs[CS_LP_PT] = pt_g
    else:
        alpha = 1.0 - math.exp(-(t - t_prev) / K[K_LOWPASS_TAU])
        cs[CS_LP_PS] += alpha * (ps_g - cs[CS_LP_PS])
        cs[CS_LP_PT] += alpha * (pt_g - cs[CS_LP_PT])
    lp_diff = cs[CS_LP_PS] - cs[CS_LP_PT]
    x_old = x_hist[k % (n_win + 1)]
    x_hist[k % (n_win + 1)] = x
    phase = cs[CS_PHASE]
    cycle = cs[CS_CYCLE]
    if phase == PH_IDLE:
        if t >= K[K_IDLE] - 1e-9:
            cs[CS_PHASE] = PH_EXTEND
            cs[CS_CYCLE] = 1.0
            cmd[0], cmd[1], cmd[2] = 0.0, 1.0, 0.0
    elif phase == PH_EXTEND:
        if x >= K[K_X_EXT]:
            cs[CS_PHASE] = PH_EXT_DWELL
            cs[CS_T_MARK] = t
    if cs[CS_PHASE] == PH_EXT_DWELL:
        if _end_wait_over(t - cs[CS_T_MARK], pa_g, setting, K):
            cs[CS_PHASE] = PH_RETRACT
            cs[CS_T_STROKE] = t
            cmd[0], cmd[1], cmd[2] = 0.0, 0.0, 1.0
            if recovery and cs[CS_LATCHED] < 0.5:
                if lp_diff > p_crit + K[K_VAL1_MARGIN]:
                    cmd[0] = 1.0
                elif cs[CS_REACHED] < 0:
                    cs[CS_REACHED] = cycle - 1.0  # tank already at its setting
    elif phase == PH_RETRACT:
        if cmd[0] > 0.5:
            dur = t - cs[CS_T_STROKE]
            if lp_diff <= p_crit:
                cmd[0] = 0.0
                if cs[CS_REACHED] < 0:
                    cs[CS_REACHED] = cycle
            elif (
                dur >= K[K_WD_START] - 1e-9 and k >= n_win and abs(x_old - x) < K[K_WD_TRAVEL]
            ) or dur >= K[K_WD_MAX_STROKE] - 1e-9:
                cmd[0] = 0.0
                cs[CS_LATCHED] = 1.0
                if cs[CS_REACHED] < 0:
                    cs[CS_REACHED] = cycle
        if x <= K[K_X_RET]:
            cs[CS_PHASE] = PH_RET_DWELL
            cs[CS_T_MARK] = t
    elif phase == PH_RET_DWELL:
        if _end_wait_over(t - cs[CS_T_MARK], pb_g, setting, K):
            if n_cycles > 0:
                stop = cycle >= n_cycles
            elif not recovery:
                stop = cycle >= K[K_CONV_CYCLES]
            else:
                reached = cs[CS_REACHED]
                stop = (reached >= 0 and cycle >= reached + K[K_EXTRA_CYCLES]) or (
                    cycle >= K[K_MAX_CYCLES]
                )
            if stop:
                cs[CS_PHASE] = PH_STOP
                cs[CS_T_STOP] = t
                cmd[0], cmd[1], cmd[2] = 0.0, 0.0, 0.0
            else:
                cs[CS_PHASE] = PH_EXTEND
                cs[CS_CYCLE] = cycle + 1.0
                cmd[0], cmd[1], cmd[2] = 0.0, 1.0, 0.0
    elif phase == PH_STOP:
        if t >= cs[CS_T_STOP] + K[K_TAIL] - 1e-9:
            return True
    return False


@njit(cache=True)
def run_controller(t, x, p_a, p_b, p_s, p_t, p_amb, target, K):
    """Run the bench controller on measured signals (e.g. a recorded run).

    Parameters
    ----------
    t : ndarray
        Sample times [s].
    x : ndarray
        Position [m].
    p_a, p_b, p_s, p_t : ndarray
        Pressures, absolute [Pa]; a NaN (dropped sample) holds the last value.
    p_amb : float
        Ambient pressure [Pa abs].
    target : Target
        Supply setting and critical pressure (gauge) [Pa], recovery run, cycles to
        run (0 for the bench's stop rules) (kernel_args.Target).
    K : ndarray
        ControllerSettings vector.

    Returns
    -------
    cmd : ndarray
        (n, 3) valve commands after each sample's tick (1.0 energised).
    n_end : int
        Samples until the controlled run ended (n if it did not).
    """
    n = t.shape[0]
    out = np.zeros((n, 3))
    cmd = np.zeros(3)
    cmd[2] = 1.0
    state = controller_init(K)
    last = np.array([0.0, p_amb, p_amb, p_amb, p_amb])
    n_end = n
    for k in range(n):
        vals = (x[k], p_a[k], p_b[k], p_s[k], p_t[k])
        for i in range(5):
            if math.isfinite(vals[i]):
                last[i] = vals[i]
        reading = Reading(
            x=last[0],
            pa_g=last[1] - p_amb,
            pb_g=last[2] - p_amb,
            ps_g=last[3] - p_amb,
            pt_g=last[4] - p_amb,
        )
        done = controller_step(k, t[k], t[k - 1] if k > 0 else t[k], reading, state, cmd, K, target)
        for j in range(3):
            out[k, j] = cmd[j]
        if done:
            n_end = k + 1
            break
    return out, n_end
