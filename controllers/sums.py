"""Sums whose order of additions is part of their definition, so that the native core can repeat them.

Floating-point addition is not associative: the same terms summed in another order round differently. numpy's
reductions (``np.sum``, ``einsum``, ``@``) choose their order by implementation (pairwise blocks, BLAS kernels)
and may change it between releases or array layouts. The laws' reductions are written with these two
functions instead, whose order is fixed by the semantics of ``np.add.accumulate`` (``r[k] = r[k-1] + a[k]``),
so the C law (auv_native.c, a plain ``for`` loop) performs the very same additions and agrees bit for bit.

The price is nothing measurable: one ``cumsum`` over a few dozen terms per follower.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sum_from_first", "sum_from_zero"]


def sum_from_first(terms: np.ndarray, axis: int) -> np.ndarray:
    """``((t_0 + t_1) + t_2) + ...`` along ``axis``: the C loop ``acc = t[0]; for k >= 1: acc += t[k]``."""
    terms = np.asarray(terms, dtype=float)
    return np.take(np.cumsum(terms, axis=axis), -1, axis=axis)


def sum_from_zero(terms: np.ndarray, axis: int) -> np.ndarray:
    """``((0.0 + t_0) + t_1) + ...`` along ``axis``: the C loop ``acc = 0.0; for k: acc += t[k]``.

    It equals :func:`sum_from_first` except for the sign of a zero: a sum whose every partial sum is -0.0
    is +0.0 here, as in the C loop.
    """
    return 0.0 + sum_from_first(terms, axis)
