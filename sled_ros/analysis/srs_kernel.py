"""The SRS filter bank's loop (analysis/srs.py), compiled: built ahead of time with the
integrator (sled_ros.warmup), where that build is missing by numba at its first call.
Imports numpy and model.ahead_of_time; numba only to compile."""

from __future__ import annotations

import numpy as np

from ..model.ahead_of_time import Build

SIGNATURE = 'void(f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1])'
BUILD = Build('sled_srs', __file__, {'bank_extremes': SIGNATURE})


def bank_extremes(coefficients, x, state, out):
    """Run the bank of second-order filters over x from rest, and put each one's largest and
    smallest output in out[0] and out[1].

    coefficients: (5, F) rows b0, b1, b2, a1, a2 of y[k] = b0 x[k] + b1 x[k-1] + b2 x[k-2]
    + a1 y[k-1] + a2 y[k-2] (a1, a2 with lfilter's signs reversed); state: (2, F) scratch.
    The frequencies are the inner loop: independent, so the compiler vectorizes it."""
    b0, b1, b2, a1, a2 = coefficients[0], coefficients[1], coefficients[2], coefficients[3], coefficients[4]
    y1, y2 = state[0], state[1]
    highest, lowest = out[0], out[1]
    f = b0.shape[0]
    for i in range(f):
        y1[i] = y2[i] = 0.0
        highest[i] = -np.inf
        lowest[i] = np.inf
    x1 = x2 = 0.0
    for k in range(x.shape[0]):
        xk = x[k]
        for i in range(f):
            y = b0[i] * xk + b1[i] * x1 + b2[i] * x2 + a1[i] * y1[i] + a2[i] * y2[i]
            y2[i] = y1[i]
            y1[i] = y
            highest[i] = max(highest[i], y)
            lowest[i] = min(lowest[i], y)
        x2, x1 = x1, xk


_kernel = None


def compiled():
    """bank_extremes as this process runs it: the ahead-of-time build, else numba's (compiled
    once, kept in numba's on-disk cache)."""
    global _kernel
    if _kernel is None:
        module = BUILD.load()
        if module is not None:
            _kernel = module.bank_extremes
        else:
            import numba
            _kernel = numba.njit(SIGNATURE, cache=True, nogil=True)(bank_extremes)
    return _kernel
