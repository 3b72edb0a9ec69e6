"""Cooperative (average / difference) errors of a ring of actuators (paper Eq. 18-22).

Huang et al. (Actuators 2024), Section 4.1, pair the n actuators of a parallel mechanism
in a ring, (1, 2), (2, 3), ..., (n, 1), and define for pair i = (i, i+1) (index i+1 taken
modulo n; here 0-based, so pair i is ``(i, (i + 1) % n)``):

* average error (Eq. 18, 20): ``eps_A_i = (e_i + e_{i+1}) / 2``, i.e. ``eps_A = C1 e``
  with ``e_i = p_i^d - p_i`` (Eq. 16);
* difference error, which the paper writes in two forms that are **not** equal:

  - Eq. 19 (ratio form, consistent with the synchronisation functions of Eq. 17)::

        eps_D_i = p_{i+1} / p_{i+1}^d - p_i / p_i^d
                = e_i / p_i^d - e_{i+1} / p_{i+1}^d

  - Eq. 20 / Eq. 22 (product form, ``eps_D = C2 e``)::

        eps_D_i = p_i^d e_{i+1} - p_{i+1}^d e_i
                = -(p_i^d p_{i+1}^d) * (Eq. 19)

    The paper says Eq. 20 follows from Eq. 19, but it is Eq. 19 multiplied by
    ``-p_i^d p_{i+1}^d``: the sign is flipped (for positive demands) and the scale
    changes with the demands. ``C2`` of Eq. 22 agrees with Eq. 20 row by row, including
    the wrap-around row n (``p_n^d e_1 - p_1^d e_n``), so :func:`difference_matrix`
    follows Eq. 20/22 literally, and ``form="product"`` equals ``C2 e``. Both share the
    zero set ``p_i / p_i^d = p_{i+1} / p_{i+1}^d`` of Eq. 14-15 where the demands are
    nonzero, which is what the controller drives to zero; only the sign and the gain
    differ. (Eq. 21 also has a typo, ``e = [e_1, e_1, ..., e_n]``; it means
    ``[e_1, e_2, ..., e_n]``.)

Three forms are exposed by :func:`cooperative_errors`:

``"difference"`` (default)
    The plain difference of the paper's Fig. 4: demand difference minus measured
    difference, ``eps_D_i = (p_i^d - p_{i+1}^d) - (p_i - p_{i+1}) = e_i - e_{i+1}``.
    Independent of where positions are measured from; no singularity.
``"ratio"``
    Eq. 19. Singular where a demand is zero, and the mechanism's coordinates are
    centred on mid-stroke (x in -0.05..0.05 m), so positions and demands are shifted
    by ``offset_m`` (default 0.05 m, the half stroke) to be measured from the retracted
    end (0..0.1 m) before the ratios are taken. A demand that is ~0 after the shift
    raises :class:`~pneuma_gym.errors.CommandError` (a ``ValueError``).
``"product"``
    Eq. 20 / 22 with the same ``offset_m`` shift applied to the demands (the errors are
    unchanged by the shift). Polynomial, never singular, but vanishes identically when
    all shifted demands are zero.

Sign note: for equal (shifted) demands ``d > 0``, ``"ratio"`` gives ``(e_i - e_{i+1})/d``
(same sign as ``"difference"``) and ``"product"`` gives ``-d (e_i - e_{i+1})``.

All arrays are time-major: the last axis indexes actuators, ``(..., n)``, e.g. ``(N, 3)``
for N samples of the 3-cylinder platform. Units: metres (errors of ``"difference"`` and
``"product"`` are in m and m^2, ``"ratio"`` is dimensionless). Pure numpy.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pneuma_gym.errors import CommandError, ParameterError, unknown_choice

__all__ = [
    "DEFAULT_OFFSET_M",
    "FORMS",
    "MIN_RATIO_DEMAND_M",
    "average_matrix",
    "cooperative_errors",
    "difference_matrix",
]

#: Valid values of ``form`` in :func:`cooperative_errors`.
FORMS: tuple[str, ...] = ("difference", "ratio", "product")

#: Half stroke of the paper's cylinders (100 mm stroke, mid-stroke origin), m.
DEFAULT_OFFSET_M: float = 0.05

#: Smallest |shifted demand| accepted by the ratio form, m (1 µm).
MIN_RATIO_DEMAND_M: float = 1e-6

Form = Literal["difference", "ratio", "product"]


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise ParameterError(f"n must be an integer number of actuators, got {n!r}")
    if n < 3:
        raise ParameterError(f"a ring of cooperative pairs needs n >= 3 actuators, got n={n}")
    return int(n)


def _as_actuator_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CommandError(f"{name} must be a numeric array of shape (..., n): {exc}") from None
    if arr.ndim < 1:
        raise CommandError(f"{name} must have shape (..., n) with n >= 3, got a scalar")
    if arr.shape[-1] < 3:
        raise CommandError(
            f"{name} must have shape (..., n) with n >= 3 actuators (a ring of pairs), "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise CommandError(f"{name} contains NaN or inf")
    return arr


def average_matrix(n: int) -> NDArray[np.float64]:
    """Matrix ``C1`` of Eq. 22: ``eps_A = C1 @ e``.

    Row i has 1/2 in columns i and (i + 1) mod n (pair (i, i+1) of the ring).

    Args:
        n: Number of actuators, n >= 3.

    Returns:
        ``(n, n)`` array.

    Raises:
        ParameterError: ``n`` is not an integer >= 3.
    """
    n = _check_n(n)
    eye = np.eye(n)
    return 0.5 * (eye + np.roll(eye, 1, axis=1))


def difference_matrix(demand: ArrayLike) -> NDArray[np.float64]:
    """Matrix ``C2`` of Eq. 22 built from the demands: ``eps_D = C2 @ e`` is Eq. 20.

    Row i has ``-p_{i+1}^d`` in column i and ``p_i^d`` in column (i + 1) mod n, so that
    ``(C2 e)_i = p_i^d e_{i+1} - p_{i+1}^d e_i`` (Eq. 20; Eq. 22 agrees with it,
    including the wrap-around row). Note that this is ``-p_i^d p_{i+1}^d`` times the
    ratio form of Eq. 19 (see the module docstring).

    The demands are used as given: to match ``cooperative_errors(..., form="product")``
    pass ``demand + offset_m`` (positions measured from the retracted end).

    Args:
        demand: Demands ``p^d``, shape ``(..., n)``, n >= 3 (m).

    Returns:
        ``(..., n, n)`` array (m).

    Raises:
        CommandError: malformed demand (NaN/inf, n < 3).
    """
    pd = _as_actuator_array("demand", demand)
    n = pd.shape[-1]
    eye = np.eye(n)
    shift = np.roll(eye, 1, axis=1)  # shift[i, (i+1) % n] = 1
    pd_next = np.roll(pd, -1, axis=-1)  # p_{i+1}^d
    return -pd_next[..., :, None] * eye + pd[..., :, None] * shift


def cooperative_errors(
    demand: ArrayLike,
    position: ArrayLike,
    form: Form = "difference",
    *,
    offset_m: float = DEFAULT_OFFSET_M,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Average and difference errors of the ring of pairs (Eq. 18-22).

    Pair i is ``(i, (i + 1) % n)`` (0-based); for the 3-cylinder platform the pairs are
    A = (0, 1), B = (1, 2), C = (2, 0).

    Args:
        demand: Demanded positions ``p^d``, shape ``(..., n)`` (m, mid-stroke origin for
            the paper's platform). Broadcast against ``position``.
        position: Measured positions ``p``, shape ``(..., n)`` (m, same origin).
        form: ``"difference"`` (Fig. 4, ``e_i - e_{i+1}``), ``"ratio"`` (Eq. 19) or
            ``"product"`` (Eq. 20 / ``C2 e``); see the module docstring.
        offset_m: Shift added to demands and positions before the ratio and product
            forms (m); 0.05 m measures the paper's cylinders from the retracted end.
            Ignored by ``"difference"``.

    Returns:
        ``(eps_A, eps_D)``, each of the broadcast shape ``(..., n)``. ``eps_A`` in m;
        ``eps_D`` in m (difference), dimensionless (ratio) or m^2 (product).

    Raises:
        ParameterError: unknown ``form``, non-finite ``offset_m``.
        CommandError: malformed arrays (NaN/inf, n < 3, incompatible shapes), or
            ``form="ratio"`` with a shifted demand ~0 (|p^d + offset_m| < 1 µm).
    """
    if form not in FORMS:
        raise ParameterError(unknown_choice("cooperative error form", str(form), FORMS))
    if not np.isfinite(offset_m):
        raise ParameterError(f"offset_m must be finite, got {offset_m!r}")
    pd = _as_actuator_array("demand", demand)
    p = _as_actuator_array("position", position)
    if pd.shape[-1] != p.shape[-1]:
        raise CommandError(
            f"demand and position must have the same number of actuators, "
            f"got shapes {pd.shape} and {p.shape}"
        )
    try:
        pd, p = np.broadcast_arrays(pd, p)
    except ValueError:
        raise CommandError(
            f"demand and position shapes {pd.shape} and {p.shape} do not broadcast"
        ) from None

    e = pd - p  # Eq. 16
    e_next = np.roll(e, -1, axis=-1)
    eps_a = 0.5 * (e + e_next)  # Eq. 18 / 20

    if form == "difference":
        eps_d = e - e_next
    else:
        pd_s = pd + offset_m
        pd_next = np.roll(pd_s, -1, axis=-1)
        if form == "ratio":
            small = np.abs(pd_s) < MIN_RATIO_DEMAND_M
            if np.any(small):
                idx = tuple(int(i) for i in np.argwhere(small)[0])
                raise CommandError(
                    f"ratio form (Eq. 19) is singular: demand + offset_m is ~0 "
                    f"(|.| < {MIN_RATIO_DEMAND_M} m) at index {idx}; measure positions "
                    f"from the retracted end (offset_m={offset_m}) or use "
                    f"form='difference'"
                )
            ratio = (p + offset_m) / pd_s
            eps_d = np.roll(ratio, -1, axis=-1) - ratio  # Eq. 19
        else:  # product, Eq. 20
            eps_d = pd_s * e_next - pd_next * e
    return eps_a, eps_d
