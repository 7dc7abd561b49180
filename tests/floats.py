"""Comparing floats in tests so that they hold on any x86-64 CPU.

MKL and ATen pick their kernels by CPU (AVX-512, AVX2, or the plain path that
ATEN_CPU_CAPABILITY=default forces) and MKL also by memory alignment, so a result computed
two ways (chunked vs one pass, batched vs alone, a fast path vs its reference twin), or the
same way into another allocation, may differ in its last bits from one machine to the next.
So the tests compare computed floats within a tolerance counted in units of the dtype's
epsilon (`assert_close_ulps`), and compare bit for bit only values that were copied: a cache
read back, a serializer's round trip, a slice, a state carried through unchanged
(`assert_same_bits`), where any difference at all is a bug, not rounding. Integers and
booleans (masks, labels, contacts) are exact by nature and go through `assert_same_bits` too.
"""
from __future__ import annotations

import numpy as np
import torch


def eps(x) -> float:
    """Machine epsilon of x's dtype (a tensor, an array, or a dtype): 2**-23 for float32."""
    dtype = x.dtype if hasattr(x, "dtype") else x
    if isinstance(dtype, torch.dtype):
        return torch.finfo(dtype).eps
    return float(np.finfo(dtype).eps)


def _np(x) -> np.ndarray:
    return x.detach().cpu().contiguous().numpy() if isinstance(x, torch.Tensor) else np.ascontiguousarray(x)


def same_bits(a, b) -> bool:
    """a and b have one dtype and shape and the same bytes (NaN == NaN, -0.0 != 0.0)."""
    a, b = _np(a), _np(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same_bits(a, b, what: str = "") -> None:
    """For copied floats, integers and booleans only: a and b hold the same bits (module docstring)."""
    na, nb = _np(a), _np(b)
    assert na.dtype == nb.dtype and na.shape == nb.shape, f"{what}: {na.dtype}{na.shape} vs {nb.dtype}{nb.shape}"
    if na.tobytes() != nb.tobytes():
        diff = np.abs(na.astype(np.float64) - nb.astype(np.float64)) if na.dtype.kind == "f" else na != nb
        raise AssertionError(f"{what}: not the same bits ({int((na != nb).sum())} of {na.size} differ, "
                             f"max |a - b| {float(np.max(diff)):.3g}); these values are copies, not results")


def assert_close_ulps(a, b, ulps: float, scale: float | None = None, what: str = "") -> None:
    """|a - b| <= ulps * eps(dtype) * scale, element-wise; scale defaults to max(|a|, |b|).

    A sum or product chain of n terms is exact to about n rounding errors of the size of its
    operands, not of its result, so the bound is on the array's magnitude (a norm-wise bound)
    and not per element; `ulps` is that count of rounding errors, justified at the call site.
    """
    na, nb = _np(a), _np(b)
    assert na.shape == nb.shape, f"{what}: shapes {na.shape} vs {nb.shape}"
    e = max(eps(na.dtype), eps(nb.dtype))  # a float32 result against a float64 reference: float32's
    if scale is None:
        scale = float(max(np.abs(na).max(initial=0.0), np.abs(nb).max(initial=0.0)))
    np.testing.assert_allclose(na, nb, rtol=0, atol=ulps * e * max(scale, np.finfo(np.float32).tiny), err_msg=what)
