"""Oustaloup's recursive approximation of ``s^alpha`` (the FOMCON default; docs/paper.md section 4).

Designed in continuous time with ``2 n + 1`` real zero/pole pairs spread over the design band, then
discretised by Tustin without prewarping: Tustin keeps the phase and only warps frequency, so the
magnitude error is ``(tan(wT/2)/(wT/2))^alpha`` (< 0.5 dB below 500 rad/s at T = 2 ms). Tustin maps
the whole continuous axis below Nyquist, so the default upper design edge, the sampling rate
``2 pi/T``, lies above Nyquist on purpose; prewarping cannot do that, and matched-z was less
accurate. Measured 1 dB / 5 deg band, n = 5, default design band, T = 2 ms: 0.032-770 rad/s for
|alpha| = 0.3, 0.072-410 for 0.65, 0.10-300 for 0.9 (negative orders alike). Runs as six
second-order sections (about 30 multiply-adds a sample).
"""

from __future__ import annotations

import math
import operator

import numpy as np

from onboard.fractional.base import SosOperator, check_order, check_period, integer_zpk, split_order

DEFAULT_W_LOW_RAD_S = 0.01
"""Default lower design edge (rad/s): well below the slow closed-loop pair (~0.6 rad/s)."""


class OustaloupOperator(SosOperator):
    """Streaming Oustaloup ``D^order``: ``n`` (default 5) gives ``2 n + 1`` zero/pole pairs over
    ``band_rad_s = (w_low, w_high)`` (default ``(0.01, 2 pi/dt_s)``). Orders with
    ``|order| >= 1`` are ``D^n D^frac`` as in :class:`CfeOperator`. ``w_low_rad_s`` alone moves
    the lower edge (an onboard parameter; e.g. the inverse run length); ``band_rad_s`` wins."""

    __slots__ = ("n", "band_rad_s")

    def __init__(
        self,
        order: float,
        dt_s: float,
        *,
        n: int = 5,
        band_rad_s: tuple[float, float] | None = None,
        w_low_rad_s: float = DEFAULT_W_LOW_RAD_S,
    ) -> None:
        order, dt_s = check_order(order), check_period(dt_s)
        self.n = operator.index(n)
        if self.n < 1:
            raise ValueError(f"Oustaloup n must be an integer >= 1, got {self.n}")
        w_low, w_high = band_rad_s or (w_low_rad_s, 2.0 * math.pi / dt_s)
        w_low, w_high = float(w_low), float(w_high)
        if not (math.isfinite(w_high) and 0.0 < w_low < w_high):
            raise ValueError(
                f"Oustaloup band must satisfy 0 < w_low < w_high (rad/s), got {band_rad_s!r}"
            )
        self.band_rad_s = (w_low, w_high)
        int_order, frac = split_order(order)
        zeros, poles, gain = integer_zpk(int_order, dt_s)
        if frac:
            from scipy import signal  # at construction only (~0.9 s to load)

            frac_zeros, frac_poles, frac_gain = signal.bilinear_zpk(
                *_oustaloup_zpk(frac, self.n, w_low, w_high), fs=1.0 / dt_s
            )
            zeros, poles = np.concatenate((zeros, frac_zeros)), np.concatenate((poles, frac_poles))
            gain *= frac_gain
        super().__init__(order, dt_s, zeros, poles, gain)


def _oustaloup_zpk(
    alpha: float, n: int, w_low: float, w_high: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Continuous zpk of Oustaloup's approximation of ``s^alpha`` over ``[w_low, w_high]``."""
    k = np.arange(-n, n + 1)
    ratio = w_high / w_low
    zeros = -w_low * ratio ** ((k + n + 0.5 * (1.0 - alpha)) / (2 * n + 1))
    poles = -w_low * ratio ** ((k + n + 0.5 * (1.0 + alpha)) / (2 * n + 1))
    return zeros, poles, w_high**alpha
