"""The plant's substep loop compiled with numba: :meth:`Dynamics.advance` and
:meth:`Terrain.contacts` transcribed operation for operation onto flat arrays.

Why: the desk experiment, the tuner and the lockstep simulator spend most of their time in
``advance`` (four 0.5 ms substeps per 2 ms period, ~30 us in CPython on the benchmark machine;
~1 us compiled). The transcription keeps every floating-point operation and its order (no
``fastmath``, so LLVM neither reassociates nor fuses), and ``math.sin``/``cos``/``sqrt`` are
the same libm functions CPython calls: the trajectories are bit-identical to the Python code,
which stays the reference and the fallback (tests/unit/sim_bridge/test_plant_kernel.py).

Used when numba imports and ``SPHEREPILOT_JIT`` is not ``0``; compiled once per change of this
file and cached on disk (``cache=True``, a few seconds), then loaded in ~1 s per process by
:func:`warm_up` when the plant is built, never at a step.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

# constants of Dynamics packed in one array (indices below), so a call passes few arguments
C_INV_M, C_INV_I1, C_INV_JR, C_E, C_R, C_ZETA, C_KD, C_EPS, C_INV_W_EPS, C_G, C_I1 = range(11)
N_CONSTS = 11
# contact rows: depth/fn, nx, nz, k/ft, c, mu, delta, id (the Python Contact tuple's order)
CONTACT_COLS = 8

_njit: Callable[..., Any] | None
try:  # numba is a dependency, but the Python reference must run without it too
    from numba import njit as _njit
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _njit = None


def enabled() -> bool:
    """True when the compiled kernel is used (numba present, ``SPHEREPILOT_JIT`` not "0")."""
    return _njit is not None and os.environ.get("SPHEREPILOT_JIT", "1") != "0"


def _contacts(cx: float, cz: float, lo: float, hi: float, inv_cell: float, n_cells: int,
              r: float, faces: np.ndarray, face_ptr: np.ndarray, face_idx: np.ndarray,
              verts: np.ndarray, vert_ptr: np.ndarray, vert_idx: np.ndarray,
              out: np.ndarray) -> int:
    """:meth:`Terrain.contacts` into ``out`` (rows in the same order); returns the count."""
    if cx < lo:
        cell = n_cells  # the left catch-all
    elif cx >= hi:
        cell = n_cells + 1  # the right one
    else:
        cell = int((cx - lo) * inv_cell)
        if cell >= n_cells:  # pragma: no cover - float edge the Python code would not survive
            cell = n_cells - 1
    m = 0
    for q in range(face_ptr[cell], face_ptr[cell + 1]):
        f = faces[face_idx[q]]
        x0, z0, dx, dz, length, nx, nz = f[0], f[1], f[2], f[3], f[4], f[5], f[6]
        ex = cx - x0
        ez = cz - z0
        s = ex * nx + ez * nz
        if 0.0 < s < r:
            t = ex * dx + ez * dz
            if 0.0 < t < length:
                row = out[m]
                row[0] = r - s
                row[1] = nx
                row[2] = nz
                row[3] = f[7]
                row[4] = f[8]
                row[5] = f[9]
                row[6] = f[10]
                row[7] = f[11]
                m += 1
    for q in range(vert_ptr[cell], vert_ptr[cell + 1]):
        v = verts[vert_idx[q]]
        vx, vz, pdx, pdz, ndx, ndz = v[0], v[1], v[2], v[3], v[4], v[5]
        ex = cx - vx
        ez = cz - vz
        if ex * pdx + ez * pdz >= 0.0 and ex * ndx + ez * ndz <= 0.0:
            dist2 = ex * ex + ez * ez
            if 0.0 < dist2 < r * r:
                dist = math.sqrt(dist2)
                row = out[m]
                row[0] = r - dist
                row[1] = ex / dist
                row[2] = ez / dist
                row[3] = v[6]
                row[4] = v[7]
                row[5] = v[8]
                row[6] = v[9]
                row[7] = v[10]
                m += 1
    return m


def _advance(s: tuple[float, ...], tau_target_nm: float, n: int, h: float, motor_alpha: float,
             fb: np.ndarray, ib: np.ndarray, work: np.ndarray) -> tuple[Any, ...]:
    """:meth:`Dynamics.advance`: ``(state, last normal force, shell centre (x, xd, z, zd))``."""
    # the packed tables (see pack()): few arguments, because numba's dispatch costs per argument
    n_cells, n_faces, n_verts, n_features, max_contacts = ib[0], ib[1], ib[2], ib[3], ib[4]
    o = 5
    face_ptr = ib[o:o + n_cells + 3]
    o += n_cells + 3
    vert_ptr = ib[o:o + n_cells + 3]
    o += n_cells + 3
    face_idx = ib[o:o + face_ptr[n_cells + 2]]
    o += face_ptr[n_cells + 2]
    vert_idx = ib[o:o + vert_ptr[n_cells + 2]]
    k = fb[:N_CONSTS]
    grid = fb[N_CONSTS:N_CONSTS + 3]
    o = N_CONSTS + 3
    faces = fb[o:o + 12 * n_faces].reshape((n_faces, 12))
    o += 12 * n_faces
    verts = fb[o:o + 11 * n_verts].reshape((n_verts, 11))
    ft_prev = work[:n_features]
    out = work[n_features:n_features + CONTACT_COLS * max_contacts].reshape(
        (max_contacts, CONTACT_COLS))
    X, Xd, Z, Zd, th, thd, phi, phid, tau = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
    inv_m, inv_i1, inv_jr, e, r = k[C_INV_M], k[C_INV_I1], k[C_INV_JR], k[C_E], k[C_R]
    zeta, kd, eps, inv_w_eps = k[C_ZETA], k[C_KD], k[C_EPS], k[C_INV_W_EPS]
    lo, hi, inv_cell = grid[0], grid[1], grid[2]
    hg = h * k[C_G]
    hm, hi1, hj = h * inv_m, h * inv_i1, h * inv_jr
    i1_h = k[C_I1] / h
    w0 = inv_m + r * r * inv_i1
    e2_jr = e * e * inv_jr
    half_h = 0.5 * h
    fn_total = 0.0
    cm = 0.0
    sm = 0.0
    for _ in range(n):
        tau += (tau_target_nm - tau) * motor_alpha
        esp = e * math.sin(phi)
        ecp = e * math.cos(phi)
        x = X - esp
        z = Z + ecp
        xd = Xd - ecp * phid
        zd = Zd - esp * phid
        tq = tau - zeta * (thd + phid)
        qth = tq
        if kd != 0.0:
            drag = kd * math.sqrt(xd * xd + zd * zd)
            fx = -drag * xd
            fz = -drag * zd
        else:
            fx = fz = 0.0
        m = _contacts_jit(x, z, lo, hi, inv_cell, n_cells, r, faces, face_ptr, face_idx, verts,
                          vert_ptr, vert_idx, out)
        fn_total = 0.0
        if m:
            rres = 0.0
            for i in range(m):
                row = out[i]
                d, nx, nz, kk, c, delta, fid = row[0], row[1], row[2], row[3], row[4], row[6], \
                    int(row[7])
                fn = kk * d - c * (xd * nx + zd * nz)
                if fn < 0.0:
                    fn = 0.0
                ft = ft_prev[fid] if fn > 0.0 else 0.0
                row[0] = fn
                row[3] = ft
                fn_total += fn
                fx += fn * nx + ft * nz
                fz += fn * nz - ft * nx
                qth -= r * ft
                rres += delta * fn
            if rres != 0.0:  # rolling resistance, never reversing thd within the substep
                rr = thd * inv_w_eps
                trr = rres * (1.0 if rr > 1.0 else (-1.0 if rr < -1.0 else rr))
                cap = i1_h * (thd if thd > 0.0 else -thd)
                qth -= trr if -cap <= trr <= cap else (cap if trr > 0.0 else -cap)
        Xd += hm * fx
        Zd += hm * fz - hg
        thd += hi1 * qth
        phid += hj * (tq - ecp * fx - esp * fz)
        if m:  # friction Jacobian at the substep's midpoint angle (no O(h) drift)
            phi_mid = phi + half_h * phid
            cm = math.cos(phi_mid)
            sm = math.sin(phi_mid)
        for i in range(m):
            row = out[i]
            fn, nx, nz, ft0, mu, fid = row[0], row[1], row[2], row[3], row[5], int(row[7])
            if fn <= 0.0:
                ft_prev[fid] = 0.0
                continue
            tx = nz
            tz = -nx
            pt = cm * tx + sm * tz
            slip = (Xd - e * cm * phid) * tx + (Zd - e * sm * phid) * tz - r * thd
            w = w0 + e2_jr * pt * pt
            lim = mu * fn
            ft = -(slip - h * w * ft0) / (eps / lim + h * w)
            if ft > lim:
                ft = lim
            elif ft < -lim:
                ft = -lim
            ft_prev[fid] = ft
            df = ft - ft0
            Xd += hm * df * tx
            Zd += hm * df * tz
            thd -= hi1 * df * r
            phid -= hj * df * e * pt
        X += h * Xd
        Z += h * Zd
        th += h * thd
        phi += h * phid
    # the shell centre of the new state, as Dynamics.to_centre computes it (for PlantState)
    sp = math.sin(phi)
    cp = math.cos(phi)
    centre = (X - e * sp, Xd - e * cp * phid, Z + e * cp, Zd - e * sp * phid)
    return (X, Xd, Z, Zd, th, thd, phi, phid, tau), fn_total, centre


def pack(consts: np.ndarray, tables: tuple[Any, ...],
         n_features: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(fb, ib, work)`` for :func:`advance_jit` from the Dynamics constants and
    :meth:`Terrain.kernel_tables` (without its ``max_contacts``, given last): floats (constants,
    grid, face and vertex rows), integers (sizes, CSR pointers and indices) and the mutable
    work array (warm-start friction per feature, then the contact rows)."""
    grid, n_cells, faces, face_ptr, face_idx, verts, vert_ptr, vert_idx, max_contacts = tables
    fb = np.concatenate((consts, grid, faces.ravel(), verts.ravel()))
    header = [n_cells, len(faces), len(verts), max(1, n_features), max_contacts]
    ib = np.concatenate((np.array(header),
                         face_ptr, vert_ptr, face_idx, vert_idx)).astype(np.int64)
    work = np.zeros(max(1, n_features) + CONTACT_COLS * max_contacts)
    return fb, ib, work


def warm_up(packed: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Call the kernel once with the argument types of every step (zero substeps: no state
    changes), so it is loaded from the disk cache, or compiled, before the simulation runs."""
    if advance_jit is not None:
        advance_jit((0.0,) * 9, 0.0, 0, 0.0005, 1.0, *packed)


if _njit is not None:
    _contacts_jit = _njit(cache=True, nogil=True)(_contacts)
    advance_jit: Callable[..., tuple[Any, ...]] | None = _njit(cache=True, nogil=True)(_advance)
else:  # pragma: no cover
    _contacts_jit = _contacts
    advance_jit = None
