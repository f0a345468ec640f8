"""Circle vs piecewise-linear terrain: closest-feature contact with a grid broad phase.

Each polyline is split into faces (open segments) and vertices. A face touches the shell when
the centre ``c`` projects inside it (``0 < t < len``) and its signed distance ``s = (c - p0).n``
along the outward normal ``n`` is in ``(0, R)``. A vertex touches when it is convex (or a polyline
end), ``c`` lies in its Voronoi wedge (``(c - v).d_prev >= 0`` and ``(c - v).d_next <= 0``) and
``|c - v| < R``; its normal is ``(c - v) / |c - v|``. So a flat face, a ramp foot (two faces at
a concave corner) and a ramp top or drop edge (one convex vertex) are all exact, and the depth
``d = R - distance`` and normal are continuous where a face hands over to a vertex.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .course import FAR_M, Course, Surface
from .params import ContactMaterial, PlantParams

Contact = tuple[float, float, float, float, float, float, float, int]
"""``(depth_m, nx, nz, stiffness_n_m, damping_n_s_m, friction_mu, rolling_resistance_m, id)``.

``id`` numbers the terrain feature (face or vertex) in ``range(Terrain.n_features)``.
"""

_Face = tuple[float, float, float, float, float, float, float, float, float, float, float, int]
_Vertex = tuple[float, float, float, float, float, float, float, float, float, float, int]
_Cell = tuple[tuple[_Face, ...], tuple[_Vertex, ...]]

CELL_M = 0.05
"""Broad-phase cell width."""


def _material(params: PlantParams, surface: Surface) -> tuple[float, float, float, float]:
    m: ContactMaterial = params.foam if surface.material == "foam" else params.hard_floor
    damping = m.damping_n_s_m * surface.damping_scale if params.contact_damping else 0.0
    delta = m.rolling_resistance_m if params.rolling_resistance else 0.0
    return (m.stiffness_n_m * surface.stiffness_scale, damping, m.friction_mu, delta)


class Terrain:
    """Course compiled for fast contact queries with a shell of radius ``R``."""

    __slots__ = ("_r", "_lo", "_hi", "_inv_cell", "_cells", "_left", "_right", "n_features")

    def __init__(self, course: Course, params: PlantParams) -> None:
        r = params.radius_m
        faces: list[tuple[_Face, float, float]] = []  # (face, xmin, xmax) with margin R
        verts: list[tuple[_Vertex, float, float]] = []
        for surface in course.surfaces:
            mat = _material(params, surface)
            pts = surface.points
            dirs: list[tuple[float, float]] = []
            for (xa, za), (xb, zb) in zip(pts, pts[1:], strict=False):
                length = math.hypot(xb - xa, zb - za)
                dx, dz = (xb - xa) / length, (zb - za) / length
                dirs.append((dx, dz))
                face = (xa, za, dx, dz, length, -dz, dx, *mat, len(faces) + len(verts))
                faces.append((face, min(xa, xb) - r, max(xa, xb) + r))
            for i, (vx, vz) in enumerate(pts):
                if abs(vx) >= FAR_M:
                    continue
                pdx, pdz = dirs[i - 1] if i > 0 else (0.0, 0.0)
                ndx, ndz = dirs[i] if i < len(dirs) else (0.0, 0.0)
                if pdx * ndz - pdz * ndx > 1e-12:  # left turn: concave corner, faces cover it
                    continue
                vert = (vx, vz, pdx, pdz, ndx, ndz, *mat, len(faces) + len(verts))
                verts.append((vert, vx - r, vx + r))
        self.n_features = len(faces) + len(verts)
        finite = [v[0][0] for v in verts] or [0.0]
        self._r = r
        self._lo = min(finite) - 2.0 * r
        self._hi = max(finite) + 2.0 * r if verts else self._lo
        self._inv_cell = 1.0 / CELL_M

        def gather(a: float, b: float) -> _Cell:
            return (
                tuple(f for f, lo, hi in faces if lo <= b and hi >= a),
                tuple(v for v, lo, hi in verts if lo <= b and hi >= a),
            )

        n_cells = max(0, math.ceil((self._hi - self._lo) / CELL_M))
        self._cells = tuple(
            gather(self._lo + i * CELL_M, self._lo + (i + 1) * CELL_M) for i in range(n_cells)
        )
        self._left = gather(-math.inf, self._lo)
        self._right = gather(self._hi, math.inf)

    def contacts(self, cx: float, cz: float) -> list[Contact]:
        """Active contacts of the shell centred at ``(cx, cz)`` (empty list when airborne)."""
        if cx < self._lo:
            faces, verts = self._left
        elif cx >= self._hi:
            faces, verts = self._right
        else:
            faces, verts = self._cells[int((cx - self._lo) * self._inv_cell)]
        r = self._r
        out: list[Contact] = []
        for x0, z0, dx, dz, length, nx, nz, k, c, mu, delta, fid in faces:
            ex = cx - x0
            ez = cz - z0
            s = ex * nx + ez * nz
            if 0.0 < s < r:
                t = ex * dx + ez * dz
                if 0.0 < t < length:
                    out.append((r - s, nx, nz, k, c, mu, delta, fid))
        for vx, vz, pdx, pdz, ndx, ndz, k, c, mu, delta, fid in verts:
            ex = cx - vx
            ez = cz - vz
            if ex * pdx + ez * pdz >= 0.0 and ex * ndx + ez * ndz <= 0.0:
                dist2 = ex * ex + ez * ez
                if 0.0 < dist2 < r * r:
                    dist = math.sqrt(dist2)
                    out.append((r - dist, ex / dist, ez / dist, k, c, mu, delta, fid))
        return out

    def kernel_tables(self) -> tuple[Any, ...]:
        """The broad phase and features as flat arrays for :mod:`.kernel`: ``(grid, n_cells,
        faces, face_ptr, face_idx, verts, vert_ptr, vert_idx, max_contacts)`` with
        ``grid = [lo, hi, 1/cell]``, feature rows in the tuples' order and, per cell (then the
        left and the right catch-alls), CSR lists of rows in the order :meth:`contacts` visits
        them."""
        cells = (*self._cells, self._left, self._right)
        face_rows: dict[int, int] = {}
        vert_rows: dict[int, int] = {}
        faces: list[tuple[float, ...]] = []
        verts: list[tuple[float, ...]] = []
        face_idx: list[int] = []
        vert_idx: list[int] = []
        face_ptr, vert_ptr = [0], [0]
        for cell_faces, cell_verts in cells:
            for f in cell_faces:
                if f[-1] not in face_rows:
                    face_rows[f[-1]] = len(faces)
                    faces.append(tuple(float(v) for v in f))
                face_idx.append(face_rows[f[-1]])
            for v in cell_verts:
                if v[-1] not in vert_rows:
                    vert_rows[v[-1]] = len(verts)
                    verts.append(tuple(float(x) for x in v))
                vert_idx.append(vert_rows[v[-1]])
            face_ptr.append(len(face_idx))
            vert_ptr.append(len(vert_idx))
        max_contacts = max((len(f) + len(v) for f, v in cells), default=0)
        return (
            np.array([self._lo, self._hi, self._inv_cell]), len(self._cells),
            np.array(faces, dtype=float).reshape(-1, 12), np.array(face_ptr, dtype=np.int64),
            np.array(face_idx, dtype=np.int64), np.array(verts, dtype=float).reshape(-1, 11),
            np.array(vert_ptr, dtype=np.int64), np.array(vert_idx, dtype=np.int64),
            max(1, max_contacts),
        )

    def spring_energy_j(self, cx: float, cz: float) -> float:
        """Elastic energy ``sum 0.5 k d^2`` stored in the contact springs."""
        return sum(0.5 * c[3] * c[0] * c[0] for c in self.contacts(cx, cz))
