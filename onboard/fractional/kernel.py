"""The streaming operators' ``reset``/``preview``/``step`` compiled with numba (eq. 14-18), for
the compiled F-AIHSMC (``FAI_IMPL = 1``) and on their own (:class:`CompiledOperator`).

Several operators live in one :class:`OperatorBank`: an index row per operator and two flat
arrays, the coefficients (fixed once built) and the state (changed in place; nothing allocated
per sample). A bank is packed from the Python operators (:func:`pack`), which stay the
reference definition: the second-order-section cascade of :class:`~.base.SosOperator` (CFE,
Oustaloup) and the short-memory sum of :class:`~.gl.GrunwaldLetnikovOperator` with its integer
part, transcribed operation for operation (no ``fastmath``), so the outputs are bit-identical;
GL's weighted sum is numpy's BLAS dot in both (tests/unit/onboard/test_fractional_kernel.py).

Layout of operator ``k`` (``index[k]`` = kind, sections, coefficient start, state start, GL
memory ``L``): coefficients ``[gain_now, order > 0, w0, sections x (b0 b1 b2 a1 a2), GL tail
w_L..w_1]``, state ``[offset, z1 (sections), z2 (sections), GL history, GL position, GL buffer
(2 L)]``. A GL operator's sections are its integer part.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from onboard.fractional.base import FractionalOperator, SosOperator
from onboard.fractional.gl import GrunwaldLetnikovOperator
from onboard.model_kernel import njit

KIND_SOS, KIND_GL = 0, 1
I_KIND, I_SECTIONS, I_COEF, I_STATE, I_LENGTH = range(5)
C_GAIN_NOW, C_POSITIVE, C_W0, C_SECTIONS = range(4)
S_OFFSET, S_Z = 0, 1


class OperatorBank(NamedTuple):
    """Operators packed for the kernels: ``layout`` (int64, one row per operator: the kernels'
    ``index``), ``coef`` and ``state`` (float64, flat)."""

    layout: np.ndarray
    coef: np.ndarray
    state: np.ndarray


def pack(operators: Sequence[FractionalOperator]) -> OperatorBank:
    """The operators' coefficients and (fresh: zero history) state in one bank, in order."""
    rows: list[list[int]] = []
    coef: list[float] = []
    state_size = 0
    for op in operators:
        if isinstance(op, GrunwaldLetnikovOperator):
            integer = op._integer
            sections = integer._sections if integer is not None else ()
            kind, w0, length, tail = KIND_GL, op._w0, op._length, [float(w) for w in op._tail]
        elif isinstance(op, SosOperator):
            sections, kind, w0, length, tail = op._sections, KIND_SOS, 0.0, 0, []
        else:
            raise TypeError(f"no compiled form of {type(op).__name__}")
        rows.append([kind, len(sections), len(coef), state_size, length])
        coef += [op.gain_now, 1.0 if op.order > 0 else 0.0, w0]
        coef += [value for section in sections for value in section] + tail
        state_size += 1 + 2 * len(sections) + (2 + 2 * length if kind == KIND_GL else 0)
    return OperatorBank(np.array(rows, dtype=np.int64).reshape(-1, 5), np.array(coef),
                        np.zeros(state_size))  # fmt: skip


def pass_through_bank(count: int) -> OperatorBank:
    """``count`` operators without sections (output = input): a bank to load the kernels with
    before the real operators are known (no scipy design)."""
    layout = np.array([[KIND_SOS, 0, 3 * k, k, 0] for k in range(count)], dtype=np.int64)
    return OperatorBank(layout, np.zeros(3 * count), np.zeros(count))


def reset(index: np.ndarray, coef: np.ndarray, state: np.ndarray, k: int,
          initial_value: float) -> None:
    """``reset(initial_value)`` of operator ``k``: history to zero, the Caputo offset for
    ``order > 0``."""
    c, s = index[k, I_COEF], index[k, I_STATE]
    size = 1 + 2 * index[k, I_SECTIONS]
    if index[k, I_KIND] == KIND_GL:
        size += 2 + 2 * index[k, I_LENGTH]
    state[s:s + size] = 0.0
    state[s + S_OFFSET] = initial_value if coef[c + C_POSITIVE] != 0.0 else 0.0


def gain_now(index: np.ndarray, coef: np.ndarray, k: int) -> float:
    """Operator ``k``'s coefficient of the current sample."""
    return coef[index[k, I_COEF] + C_GAIN_NOW]


def preview(index: np.ndarray, coef: np.ndarray, state: np.ndarray, k: int,
            value: float) -> float:
    """Operator ``k``'s output were ``value`` this period's sample; no state change."""
    c, s, n = index[k, I_COEF] + C_SECTIONS, index[k, I_STATE], index[k, I_SECTIONS]
    x = value - state[s + S_OFFSET]
    for i in range(n):  # SosOperator.preview (for GL: its integer part's)
        x = coef[c + 5 * i] * x + state[s + S_Z + i]
    if index[k, I_KIND] == KIND_SOS:
        return x
    return coef[index[k, I_COEF] + C_W0] * x + state[s + S_Z + 2 * n]


def step(index: np.ndarray, coef: np.ndarray, state: np.ndarray, k: int, value: float) -> float:
    """Commit ``value`` to operator ``k``; returns exactly :func:`preview` of it."""
    c, s, n = index[k, I_COEF] + C_SECTIONS, index[k, I_STATE], index[k, I_SECTIONS]
    x = value - state[s + S_OFFSET]
    z1, z2 = s + S_Z, s + S_Z + n
    for i in range(n):  # SosOperator.step
        j = c + 5 * i
        y = coef[j] * x + state[z1 + i]
        state[z1 + i] = coef[j + 1] * x - coef[j + 3] * y + state[z2 + i]
        state[z2 + i] = coef[j + 2] * x - coef[j + 4] * y
        x = y
    if index[k, I_KIND] == KIND_SOS:
        return x
    history, length = s + S_Z + 2 * n, index[k, I_LENGTH]  # GrunwaldLetnikovOperator.step
    y = coef[index[k, I_COEF] + C_W0] * x + state[history]
    if length:
        buffer = history + 2
        pos = int(state[history + 1])
        state[buffer + pos] = x
        state[buffer + pos + length] = x
        pos = pos + 1 if pos + 1 < length else 0
        state[history + 1] = pos
        tail = c + 5 * n
        state[history] = np.dot(coef[tail:tail + length],
                                state[buffer + pos:buffer + pos + length])  # fmt: skip
    return y


if njit is not None:
    reset = njit(cache=True, nogil=True)(reset)
    gain_now = njit(cache=True, nogil=True)(gain_now)
    preview = njit(cache=True, nogil=True)(preview)
    step = njit(cache=True, nogil=True)(step)


class CompiledOperator:
    """One operator run by the kernels, with the :class:`~.base.FractionalOperator` interface
    (built from its Python form, whose coefficients it takes; fresh history)."""

    __slots__ = ("order", "_index", "_coef", "_state")

    def __init__(self, reference: FractionalOperator) -> None:
        self.order = reference.order
        self._index, self._coef, self._state = pack([reference])

    def reset(self, initial_value: float = 0.0) -> None:
        """As the reference's ``reset``."""
        reset(self._index, self._coef, self._state, 0, float(initial_value))

    @property
    def gain_now(self) -> float:
        """Coefficient of the current input sample in the output."""
        return float(gain_now(self._index, self._coef, 0))

    def preview(self, value: float) -> float:
        """The output if ``value`` were this period's sample; no state change."""
        return float(preview(self._index, self._coef, self._state, 0, value))

    def step(self, value: float) -> float:
        """Commit ``value``; returns exactly ``preview(value)``."""
        return float(step(self._index, self._coef, self._state, 0, value))
