"""The nominal model's ``f, g`` (:meth:`onboard.model.NominalModel.dynamics_tuple`, eq.
10-12) compiled with numba, for the compiled estimator and controller kernels.

Operation for operation the Python arithmetic (no ``fastmath``; ``math.sin``/``cos``/``tanh``
are the libm functions CPython calls): bit-identical results. ``njit`` is numba's, or None
where numba is missing (the Python forms then run everywhere).
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from collections.abc import Callable, MutableMapping
from pathlib import Path
from typing import Any

import numpy as np

# the nominal model's constants (NominalModel.kernel_constants), in this order
(M_M11, M_M3RL, M_M3L, M_M22, M_GRAVITY_FACTOR, M_M3GL, M_FRICTION, M_VISCOUS, M_RADIUS,
 M_SIGN_WIDTH, M_WEIGHT, M_ROLLING, M_DRAG, M_SQUARE) = range(14)  # fmt: skip
# M_SQUARE is 2.0, the exponent of phid**2 read at run time: numba turns a literal ``w**2`` into
# ``w * w``, CPython calls libm's pow, and the two differ by an ulp for some ``w``


def use_writable_cache_dir(environ: MutableMapping[str, str] = os.environ) -> None:
    """numba caches compiled kernels beside their source, else in the user's cache directory;
    where neither is writable (an installed wheel run by a service user without a home) it
    would compile at every start: then ``NUMBA_CACHE_DIR`` is set to a directory of the
    user's in the temp dir. Before numba is imported; an explicit ``NUMBA_CACHE_DIR`` wins."""
    if "NUMBA_CACHE_DIR" in environ:
        return
    beside = Path(__file__).parent
    user = Path(environ.get("XDG_CACHE_HOME") or Path(environ.get("HOME", "/nonexistent"),
                                                      ".cache"))  # fmt: skip
    if os.access(beside, os.W_OK) or os.access(user, os.W_OK):
        return
    own = Path(tempfile.gettempdir(), f"spherepilot-numba-{os.getuid()}")
    environ["NUMBA_CACHE_DIR"] = str(own)


KERNEL_SOURCES = ("model_kernel.py", "fractional/kernel.py", "control/faihsmc_kernel.py",
                  "estimation/ekf_kernel.py")
"""The onboard modules of numba kernels; a kernel's cache holds the kernels it calls inlined."""


def drop_stale_kernel_caches(root: Path = Path(__file__).parent) -> None:
    """numba revalidates a cached kernel against its own file only, not the files of the kernels
    it calls (a changed ``dynamics`` would leave ``faihsmc_kernel``'s cached copy stale): when
    any of :data:`KERNEL_SOURCES` changed since the last start, the caches beside them are
    dropped. Checked by a hash of the sources in ``__pycache__``; skipped where that is
    read-only (an installed wheel is replaced whole, with new stamps for every file)."""
    sources = [root / name for name in KERNEL_SOURCES]
    try:
        digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
        marker = root / "__pycache__" / "spherepilot-kernels.sha256"
        if marker.exists() and marker.read_text() == digest:
            return
        for source in sources:
            for cached in (source.parent / "__pycache__").glob(f"{source.stem}.*.nb[ic]"):
                cached.unlink(missing_ok=True)
        marker.parent.mkdir(exist_ok=True)
        marker.write_text(digest)
    except OSError:
        return


use_writable_cache_dir()
drop_stale_kernel_caches()
njit: Callable[..., Any] | None
try:  # numba is a dependency; the Python forms run without it
    from numba import njit
except ImportError:  # pragma: no cover - exercised only where numba is absent
    njit = None


def available() -> bool:
    """True when numba imports (the compiled implementations can be selected)."""
    return njit is not None


def dynamics(m: np.ndarray, v: float, phi: float, w: float) -> tuple[float, float, float, float]:
    """``(f1, f2, g1, g2)``: :meth:`NominalModel.dynamics_tuple` (eq. 10-12) line for line."""
    c = math.cos(phi)
    m11, m12, m21, m22 = m[M_M11], m[M_M3RL] * c, m[M_M3L] * c, m[M_M22]
    s = math.sin(phi)
    pd2 = w ** m[M_SQUARE]  # libm's pow, as CPython's phid**2
    r1 = -(-m[M_M3RL] * s * pd2)
    r2 = -(m[M_GRAVITY_FACTOR] * m[M_M3GL] * s)
    if m[M_FRICTION] != 0.0:
        width = m[M_SIGN_WIDTH]
        if width > 0.0:
            sgn = math.tanh(v / width)
        else:
            sgn = math.copysign(1.0, v) * (1.0 if v != 0.0 else 0.0)
        tau_c = -m[M_VISCOUS] * (v / m[M_RADIUS] + w)
        normal_static_n = m[M_WEIGHT] + m[M_M3L] * pd2 * c
        r1 += tau_c - m[M_ROLLING] * normal_static_n * sgn
        r1 -= m[M_RADIUS] * (m[M_DRAG] * v * abs(v))
        r2 += tau_c
        m12 += m[M_ROLLING] * m[M_M3L] * s * sgn
    det = m11 * m22 - m12 * m21
    return ((m22 * r1 - m12 * r2) / det, (m11 * r2 - m21 * r1) / det, (m22 - m12) / det,
            (m11 - m21) / det)  # fmt: skip


if njit is not None:
    dynamics = njit(cache=True, nogil=True)(dynamics)
