"""Argument checks shared by every public function of drdmp_core.

Every check raises :class:`ValueError` whose message names the argument, what was expected and
what was received, e.g. ``"Y: expected shape (Nt, d) = (1000, 7), got (999, 7)"``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "as_array",
    "check_finite",
    "check_int",
    "check_positive",
    "check_probability",
]


def _fmt_shape(shape: Sequence[int | str | None]) -> str:
    parts = ["?" if s is None else str(s) for s in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def as_array(
    name: str,
    value,
    shape: Sequence[int | str | None] | None = None,
    *,
    ndim: int | tuple[int, ...] | None = None,
    names: Sequence[str] | None = None,
    dtype=np.float64,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to an array and check its shape and finiteness.

    Parameters
    ----------
    name : str
        Argument name used in error messages.
    value : array_like
        The value to convert.
    shape : sequence of int or None, optional
        Expected shape; ``None`` entries match any size. Checked only if given.
    ndim : int or tuple of int, optional
        Allowed numbers of dimensions (when ``shape`` is not given).
    names : sequence of str, optional
        Symbolic names of the axes (``("Nt", "d")``), used in the message.
    dtype : numpy dtype, optional
        Target dtype (float64 by default).
    finite : bool, optional
        If true (default), reject NaN and infinite entries.

    Returns
    -------
    a : ndarray
        The converted array (a view when no conversion was needed).

    Raises
    ------
    ValueError
        If the value cannot be converted, has the wrong shape or contains NaN or inf.
    """
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name}: expected a numeric array, got {type(value).__name__} ({exc})"
        ) from None
    if shape is not None:
        ok = a.ndim == len(shape) and all(
            s is None or isinstance(s, str) or a.shape[i] == s for i, s in enumerate(shape)
        )
        if not ok:
            expected = _fmt_shape(shape)
            if names is not None:
                expected = f"{_fmt_shape(names)} = {expected}"
            raise ValueError(f"{name}: expected shape {expected}, got {tuple(a.shape)}")
    elif ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if a.ndim not in allowed:
            want = " or ".join(str(n) for n in allowed)
            raise ValueError(
                f"{name}: expected an array with {want} dimensions, got shape {tuple(a.shape)}"
            )
    if finite:
        check_finite(name, a)
    return a


def check_finite(name: str, a: np.ndarray) -> None:
    """Raise ValueError if ``a`` holds NaN or inf, saying how many and where the first is."""
    if a.dtype.kind in "fc":
        bad = ~np.isfinite(a)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"{name}: expected finite values, got {int(bad.sum())} NaN/inf entries "
                f"(first at index {first}, value {a[first]!r})"
            )


def check_int(name: str, value, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """Return ``value`` as int, checking it is integral and within ``[minimum, maximum]``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, float | np.floating) and float(value).is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name}: expected an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name}: expected an integer <= {maximum}, got {value}")
    return value


def check_positive(name: str, value, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float, checking it is finite and > 0 (or >= 0 with ``allow_zero``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a positive number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}: expected a finite number {rel}, got {value!r}")
    return v


def check_probability(name: str, value, *, open_left: bool = False) -> float:
    """Return ``value`` as float in [0, 1] (or (0, 1] with ``open_left``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number in [0, 1], got {value!r}") from None
    lo_ok = v > 0 if open_left else v >= 0
    if not (np.isfinite(v) and lo_ok and v <= 1):
        interval = "(0, 1]" if open_left else "[0, 1]"
        raise ValueError(f"{name}: expected a number in {interval}, got {value!r}")
    return v
