"""Streaming fractional-order operators ``D^order`` (paper eq. 14-18, docs/paper.md section 4).

Three realisations behind one small interface, :class:`FractionalOperator`:

- ``"cfe"`` (default): Al-Alaoui + CFE (eq. 17-18), the paper's; cheap, but within 1 dB / 5 deg
  only over 0.6 decade (46-185 rad/s for alpha = 0.65 at T = 2 ms).
- ``"oustaloup"``: Oustaloup's recursive approximation (FOMCON's default), 0.07-410 rad/s for
  0.65 at 2 ms, about 30 multiply-adds a sample.
- ``"gl"``: Grunwald-Letnikov with short memory (2 s: 0.64-134 rad/s for 0.65 at 2 ms), one
  multiply-add per remembered sample.

The bands for other orders are in each module's docstring. Every operator also offers
``frequency_response(w_rad_s)`` (not part of the streaming interface) to show the difference.

Orders with ``|order| >= 1`` are composed as ``D^n D^frac``: integer part by backward differences
(``n > 0``) or backward rectangular integrators (``n < 0``, the exact inverse of the difference),
only ``frac`` by the chosen method (never ``D^(alpha+2)`` directly). ``frac`` has the sign of
``order`` (1.65 = 1 + 0.65, -1.35 = -1 - 0.35); GL keeps it in (0, 1) (-0.65 = -1 + 0.35).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

from onboard.fractional.base import FractionalOperator, SosOperator
from onboard.fractional.cfe import CfeOperator, cfe_coefficients
from onboard.fractional.gl import GrunwaldLetnikovOperator
from onboard.fractional.oustaloup import OustaloupOperator

METHODS = MappingProxyType(
    {"cfe": CfeOperator, "oustaloup": OustaloupOperator, "gl": GrunwaldLetnikovOperator}
)
"""Realisations by name; options: cfe ``cfe_order``; oustaloup ``n``, ``band_rad_s``; gl
``memory_s``."""


def make_operator(
    order: float, dt_s: float, method: str = "cfe", **options: Any
) -> FractionalOperator:
    """A fresh ``D^order`` for sampling period ``dt_s`` realised by ``method`` (see ``METHODS``).

    ``options`` go to the method's constructor (unknown ones raise TypeError). Unknown methods,
    non-finite orders and bad periods raise ValueError.
    """
    try:
        factory = METHODS[method]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown fractional method {method!r}; valid: {', '.join(sorted(METHODS))}"
        ) from None
    return factory(order, dt_s, **options)


__all__ = [
    "METHODS",
    "CfeOperator",
    "FractionalOperator",
    "GrunwaldLetnikovOperator",
    "OustaloupOperator",
    "SosOperator",
    "cfe_coefficients",
    "make_operator",
]
