"""Kinematics of the 3-DoF 2R1T pneumatic platform (Huang et al. 2024, Sec. 3.1 and 4.2.1).

Conventions
-----------
Units are metres and radians throughout.

Legs ``H = (h1, h2, h3)``
    Piston positions measured from mid-stroke: 0 = mid-stroke, positive = rod extends (up).
    Cylinder i stands at ``A_i`` on a circle of radius ``r`` around the base centroid
    ``O_1`` (paper Table 2): ``A_1 = (r, 0)``, ``A_2 = (-r/2, +sqrt(3) r/2)``,
    ``A_3 = (-r/2, -sqrt(3) r/2)``.
Pose ``(alpha, beta, h)``
    x-y Euler angles of the moving plate (rotate about x by ``alpha``, then about the new
    y by ``beta``; Eq. 3-4) and the height ``h`` of its centroid, also from mid-stroke.
Arrays
    Leg arrays have shape ``(..., 3)`` (last axis = leg 1, 2, 3). Pose functions take and
    return ``alpha``, ``beta``, ``h`` as separate arrays that broadcast against each other.
    Every function is vectorised; there are no Python loops over samples.

Equations
---------
Eq. 9 writes the kinematics as ``A H = q`` with ``q = (tan(beta)/cos(alpha), tan(alpha), h)``
and a constant 3x3 matrix ``A`` (:func:`A_matrix`). Forward kinematics (Eq. 10) and inverse
kinematics (Eq. 11, ``H = A^-1 q``) follow; the paper's printed ``A^-1`` is the exact inverse
of its ``A`` and the signs of Eq. 10 and Eq. 11 agree, so :func:`forward` and :func:`inverse`
are exact inverses of each other (round trip to ~1e-16 relative) for
``|alpha|, |beta| < pi/2``.

Signal selection (Eq. 23-24): the nine signals a controller may use are the pairwise means
``a_ij = (x_i + x_j)/2``, the pairwise differences ``e_ij = x_i - x_j`` and the positions
``x_i``, i.e. ``T @ x`` with the 9x3 matrix ``T`` of :func:`selection_matrix`. Any three of
them whose rows of ``T`` are linearly independent determine ``x`` (and hence all nine).

Example
-------
>>> from pneuma_gym import kinematics
>>> legs = kinematics.inverse(0.0, 0.1, 0.01)      # beta = 0.1 rad, h = 10 mm
>>> legs.round(6)
array([0.001662, 0.014169, 0.014169])
>>> [round(float(value), 9) for value in kinematics.forward(legs)]
[0.0, 0.1, 0.01]
>>> len(kinematics.signal_selections())             # independent triples of Eq. 24
68
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import ArrayLike

from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.params import Cylinder, Geometry

__all__ = [
    "DEFAULT_HALF_STROKE",
    "DEFAULT_RADIUS",
    "MAX_HALF_STROKE",
    "SIGNAL_NAMES",
    "A_inverse",
    "A_matrix",
    "WorkspaceExtent",
    "forward",
    "inverse",
    "inverse_jacobian",
    "is_independent",
    "jacobian",
    "pose_in_workspace",
    "selection_matrix",
    "selection_rows",
    "signal_selections",
    "signals",
    "workspace_extent",
]

DEFAULT_RADIUS: float = Geometry().radius
"""Default platform radius r, m (``Geometry().radius``)."""

DEFAULT_HALF_STROKE: float = Cylinder().half_stroke
"""Default leg limit |h_i| <= stroke/2, m (``Cylinder().half_stroke``, 0.05 m)."""

MAX_HALF_STROKE: float = Cylinder.__dataclass_fields__["stroke"].metadata["range"][1] / 2.0
"""The widest leg limit of any valid plant, m: half the largest stroke that
:class:`~pneuma_gym.params.Cylinder` accepts (2.5 m). A demand beyond it fits no plant."""

_SQRT3 = math.sqrt(3.0)


def _check_radius(radius: float) -> float:
    r = float(radius)
    if not math.isfinite(r) or r <= 0.0:
        raise ParameterError(
            f"platform radius must be a positive finite number (m), got {radius!r}"
        )
    return r


def _legs(H: ArrayLike) -> np.ndarray:
    H = np.asarray(H, dtype=float)
    if H.ndim == 0 or H.shape[-1] != 3:
        raise ValueError(f"leg positions must have shape (..., 3), got shape {H.shape}")
    return H


# --------------------------------------------------------------------------- Eq. 9, 11


def A_matrix(radius: float = DEFAULT_RADIUS) -> np.ndarray:  # noqa: N802 (paper symbol)
    """The Eq. 9 matrix ``A`` with ``A @ H = (tan(beta)/cos(alpha), tan(alpha), h)``.

    Parameters
    ----------
    radius : float
        platform radius r, m.

    Returns
    -------
    np.ndarray
        ``(3, 3)`` array; rows 1-2 in 1/m, row 3 dimensionless.
    """
    r = _check_radius(radius)
    return np.array(
        [
            [-2.0 / (3.0 * r), 1.0 / (3.0 * r), 1.0 / (3.0 * r)],
            [0.0, _SQRT3 / (3.0 * r), -_SQRT3 / (3.0 * r)],
            [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
        ]
    )


def A_inverse(radius: float = DEFAULT_RADIUS) -> np.ndarray:  # noqa: N802 (paper symbol)
    """Closed-form inverse of :func:`A_matrix` (Eq. 11): ``H = A^-1 @ q``.

    Parameters
    ----------
    radius : float
        platform radius r, m.

    Returns
    -------
    np.ndarray
        ``(3, 3)`` array; columns 1-2 in m, column 3 dimensionless.
    """
    r = _check_radius(radius)
    return np.array(
        [
            [-r, 0.0, 1.0],
            [0.5 * r, 0.5 * _SQRT3 * r, 1.0],
            [0.5 * r, -0.5 * _SQRT3 * r, 1.0],
        ]
    )


# --------------------------------------------------------------------------- Eq. 10, 11


def forward(
    H: ArrayLike, radius: float = DEFAULT_RADIUS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward kinematics (Eq. 10): leg positions -> pose.

    ``alpha = arctan(sqrt(3) (h2 - h3) / (3 r))``,
    ``beta = arctan((-2 h1 + h2 + h3) / sqrt(3 (h2 - h3)^2 + 9 r^2))``,
    ``h = (h1 + h2 + h3) / 3``.

    Parameters
    ----------
    H : ArrayLike
        leg positions from mid-stroke, m, shape ``(..., 3)``.
    radius : float
        platform radius r, m.

    Returns
    -------
    tuple[np.ndarray, np.ndarray, np.ndarray]
        ``(alpha, beta, h)``: alpha and beta in rad (within (-pi/2, pi/2)), h in m; each an
        array of shape ``(...)`` (0-d arrays for a single pose).
    """
    r = _check_radius(radius)
    H = _legs(H)
    h1, h2, h3 = H[..., 0], H[..., 1], H[..., 2]
    d = h2 - h3
    alpha = np.arctan2(_SQRT3 * d, 3.0 * r)
    beta = np.arctan2(-2.0 * h1 + h2 + h3, np.sqrt(3.0 * d * d + 9.0 * r * r))
    h = (h1 + h2 + h3) / 3.0
    return alpha, beta, h


def inverse(
    alpha: ArrayLike, beta: ArrayLike, h: ArrayLike, radius: float = DEFAULT_RADIUS
) -> np.ndarray:
    """Inverse kinematics (Eq. 11): pose -> leg positions.

    ``H = A^-1 @ (tan(beta)/cos(alpha), tan(alpha), h)``, i.e.
    ``h1 = h - r q1``, ``h2 = h + r q1/2 + sqrt(3) r q2/2``, ``h3 = h + r q1/2 - sqrt(3) r q2/2``
    with ``q1 = tan(beta)/cos(alpha)``, ``q2 = tan(alpha)``.

    Parameters
    ----------
    alpha : ArrayLike
        rotation about x, rad; any shape broadcastable with ``beta`` and ``h``.
        Must satisfy ``|alpha| < pi/2`` (no check here; see :func:`pose_in_workspace`).
    beta : ArrayLike
        rotation about the rotated y axis, rad, ``|beta| < pi/2``.
    h : ArrayLike
        centroid height from mid-stroke, m.
    radius : float
        platform radius r, m.

    Returns
    -------
    np.ndarray
        Leg positions from mid-stroke, m, shape ``broadcast(alpha, beta, h).shape + (3,)``.
    """
    r = _check_radius(radius)
    alpha, beta, h = np.broadcast_arrays(
        np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float), np.asarray(h, dtype=float)
    )
    q1 = np.tan(beta) / np.cos(alpha)
    q2 = np.tan(alpha)
    out = np.empty((*alpha.shape, 3))
    out[..., 0] = h - r * q1
    out[..., 1] = h + 0.5 * r * q1 + 0.5 * _SQRT3 * r * q2
    out[..., 2] = h + 0.5 * r * q1 - 0.5 * _SQRT3 * r * q2
    return out


def jacobian(H: ArrayLike, radius: float = DEFAULT_RADIUS) -> np.ndarray:
    """Analytic Jacobian of :func:`forward`: ``J[..., i, j] = d pose_i / d h_j``.

    Rows are (alpha, beta, h), columns legs 1-3. With ``d = h2 - h3``,
    ``N = -2 h1 + h2 + h3`` and ``D = sqrt(3 d^2 + 9 r^2)``:
    ``d alpha/dH = sqrt(3) r / (3 r^2 + d^2) * (0, 1, -1)``,
    ``d beta/dH = (D dN - N dD) / (D^2 + N^2)`` with ``dN = (-2, 1, 1)`` and
    ``dD = 3 d / D * (0, 1, -1)``, ``dh/dH = (1, 1, 1)/3``.

    Parameters
    ----------
    H : ArrayLike
        leg positions from mid-stroke, m, shape ``(..., 3)``.
    radius : float
        platform radius r, m.

    Returns
    -------
    np.ndarray
        ``(..., 3, 3)`` array; rows 1-2 in rad/m, row 3 dimensionless.
    """
    r = _check_radius(radius)
    H = _legs(H)
    h1, h2, h3 = H[..., 0], H[..., 1], H[..., 2]
    d = h2 - h3
    N = -2.0 * h1 + h2 + h3
    D = np.sqrt(3.0 * d * d + 9.0 * r * r)
    da = _SQRT3 * r / (3.0 * r * r + d * d)
    den = D * D + N * N
    dD = 3.0 * d / D
    J = np.zeros((*H.shape[:-1], 3, 3))
    J[..., 0, 1] = da
    J[..., 0, 2] = -da
    J[..., 1, 0] = -2.0 * D / den
    J[..., 1, 1] = (D - N * dD) / den
    J[..., 1, 2] = (D + N * dD) / den
    J[..., 2, :] = 1.0 / 3.0
    return J


def inverse_jacobian(
    alpha: ArrayLike, beta: ArrayLike, h: ArrayLike, radius: float = DEFAULT_RADIUS
) -> np.ndarray:
    """Analytic Jacobian of :func:`inverse`: ``K[..., i, j] = d h_i / d pose_j``.

    ``K = A^-1 @ dq/d(alpha, beta, h)`` with ``q = (tan(beta)/cos(alpha), tan(alpha), h)``.
    At matching points it is the matrix inverse of :func:`jacobian`.

    Parameters
    ----------
    alpha, beta : ArrayLike
        Euler angles, rad, ``|.| < pi/2``; broadcast against each other and ``h``.
    h : ArrayLike
        Centroid height from mid-stroke, m.
    radius : float
        platform radius r, m.

    Returns
    -------
    np.ndarray
        ``broadcast(alpha, beta, h).shape + (3, 3)``; columns 1-2 in m/rad, column 3
        dimensionless.
    """
    r = _check_radius(radius)
    alpha, beta, _ = np.broadcast_arrays(
        np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float), np.asarray(h, dtype=float)
    )
    ca = np.cos(alpha)
    cb = np.cos(beta)
    dq1_da = np.tan(beta) * np.sin(alpha) / (ca * ca)
    dq1_db = 1.0 / (cb * cb * ca)
    dq2_da = 1.0 / (ca * ca)
    K = np.zeros((*alpha.shape, 3, 3))
    # Row i of A^-1 is (c1_i r, c2_i r, 1) with c1 = (-1, 1/2, 1/2), c2 = (0, s, -s).
    c1 = np.array([-1.0, 0.5, 0.5]) * r
    c2 = np.array([0.0, 0.5 * _SQRT3, -0.5 * _SQRT3]) * r
    K[..., :, 0] = c1 * dq1_da[..., None] + c2 * dq2_da[..., None]
    K[..., :, 1] = c1 * dq1_db[..., None]
    K[..., :, 2] = 1.0
    return K


# --------------------------------------------------------------------------- workspace


def _check_leg_range(leg_min: float, leg_max: float) -> tuple[float, float]:
    lo, hi = float(leg_min), float(leg_max)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise ParameterError(
            f"leg limits must be finite with leg_min < leg_max (m), got [{leg_min!r}, {leg_max!r}]"
        )
    return lo, hi


def pose_in_workspace(
    alpha: ArrayLike,
    beta: ArrayLike,
    h: ArrayLike,
    leg_min: float = -DEFAULT_HALF_STROKE,
    leg_max: float = DEFAULT_HALF_STROKE,
    radius: float = DEFAULT_RADIUS,
    tol: float = 1e-12,
) -> np.ndarray:
    """Whether each pose is reachable with every leg inside ``[leg_min, leg_max]``.

    The pose workspace is not a box: the admissible tilt shrinks as ``h`` approaches a
    limit. This evaluates :func:`inverse` and checks the legs exactly.

    Parameters
    ----------
    alpha, beta : ArrayLike
        Euler angles, rad; broadcast against each other and ``h``. Poses with
        ``|alpha|`` or ``|beta| >= pi/2`` are outside.
    h : ArrayLike
        Centroid height from mid-stroke, m.
    leg_min, leg_max : float
        leg limits from mid-stroke, m (default ``-/+ stroke/2``).
    radius : float
        platform radius r, m.
    tol : float
        tolerance on the leg limits, m (absorbs round-off at the boundary).

    Returns
    -------
    np.ndarray
        Boolean array of shape ``broadcast(alpha, beta, h).shape``.
    """
    lo, hi = _check_leg_range(leg_min, leg_max)
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    H = inverse(alpha, beta, h, radius)
    with np.errstate(invalid="ignore"):
        legs_ok = np.all((H - lo >= -tol) & (hi - H >= -tol), axis=-1)
        angles_ok = (np.abs(alpha) < 0.5 * np.pi) & (np.abs(beta) < 0.5 * np.pi)
    return legs_ok & angles_ok


@dataclass(frozen=True)
class WorkspaceExtent:
    """Extremes of the pose over the leg box ``[leg_min, leg_max]^3``.

    Each extreme is reached at some pose in the workspace, but not all at once (the pose
    workspace is not a box; use :func:`pose_in_workspace` for a given pose).
    ``max_abs_alpha``/``max_abs_beta`` in rad, ``h_min``/``h_max``/``leg_*`` and ``radius``
    in m.
    """

    leg_min: float
    leg_max: float
    radius: float
    max_abs_alpha: float
    max_abs_beta: float
    h_min: float
    h_max: float

    @property
    def max_abs_alpha_deg(self) -> float:
        """``max_abs_alpha`` in degrees."""
        return math.degrees(self.max_abs_alpha)

    @property
    def max_abs_beta_deg(self) -> float:
        """``max_abs_beta`` in degrees."""
        return math.degrees(self.max_abs_beta)


def workspace_extent(
    leg_min: float = -DEFAULT_HALF_STROKE,
    leg_max: float = DEFAULT_HALF_STROKE,
    radius: float = DEFAULT_RADIUS,
) -> WorkspaceExtent:
    """Largest |alpha|, |beta| and the range of h reachable with legs in ``[leg_min, leg_max]``.

    Computed by evaluating :func:`forward` at the 8 corners of the leg box, where all three
    extremes lie: alpha and h are monotone in the legs, and for beta the numerator
    ``-2 h1 + h2 + h3`` is extremal at a corner with ``h2 = h3``, which also minimises the
    denominator. In closed form, with ``s = leg_max - leg_min``:
    ``tan(max|alpha|) = s / (sqrt(3) r)``, ``tan(max|beta|) = 2 s / (3 r)``,
    ``h in [leg_min, leg_max]``.

    With the paper's +-30 mm strokes and the default radius (83.14 mm), max|alpha| =
    22.62 deg (h2 = +30 mm, h3 = -30 mm), the paper's "(-22.63 deg, 22.63 deg)" (Sec. 5.2);
    beta reaches further, 25.69 deg (h1 = -30 mm, h2 = h3 = +30 mm), which the paper does
    not mention.

    Parameters
    ----------
    leg_min, leg_max : float
        leg limits from mid-stroke, m.
    radius : float
        platform radius r, m.

    Returns
    -------
    WorkspaceExtent
        A :class:`WorkspaceExtent`.
    """
    lo, hi = _check_leg_range(leg_min, leg_max)
    r = _check_radius(radius)
    corners = np.array(list(itertools.product((lo, hi), repeat=3)))
    alpha, beta, h = forward(corners, r)
    return WorkspaceExtent(
        leg_min=lo,
        leg_max=hi,
        radius=r,
        max_abs_alpha=float(np.max(np.abs(alpha))),
        max_abs_beta=float(np.max(np.abs(beta))),
        h_min=float(np.min(h)),
        h_max=float(np.max(h)),
    )


# --------------------------------------------------------------------------- Eq. 23-24

SIGNAL_NAMES: tuple[str, ...] = ("a12", "a23", "a31", "e12", "e23", "e31", "x1", "x2", "x3")
"""Names of the nine Eq. 23 signals, in the row order of :func:`selection_matrix`."""

_T = np.array(
    [
        [0.5, 0.5, 0.0],
        [0.0, 0.5, 0.5],
        [0.5, 0.0, 0.5],
        [1.0, -1.0, 0.0],
        [0.0, 1.0, -1.0],
        [-1.0, 0.0, 1.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ]
)
_T.setflags(write=False)


def selection_matrix() -> np.ndarray:
    """The Eq. 23 matrix ``T``: ``T @ x`` gives the nine signals of :data:`SIGNAL_NAMES`.

    Returns
    -------
    np.ndarray
        ``(9, 3)`` array (a fresh, writable copy).
    """
    return _T.copy()


def signals(x: ArrayLike) -> np.ndarray:
    """All nine Eq. 23 signals of leg positions ``x`` (any unit, e.g. m).

    Parameters
    ----------
    x : ArrayLike
        shape ``(..., 3)``.

    Returns
    -------
    np.ndarray
        Shape ``(..., 9)`` in the order of :data:`SIGNAL_NAMES`.
    """
    return _legs(x) @ _T.T


def _indices(names: Sequence[str]) -> tuple[int, int, int]:
    if isinstance(names, str):
        raise ParameterError(
            f"a signal selection is three signal names, e.g. ('a12', 'e23', 'x3'); got {names!r}"
        )
    names = tuple(names)
    for name in names:
        if name not in SIGNAL_NAMES:
            raise ParameterError(unknown_choice("signal", str(name), SIGNAL_NAMES))
    if len(names) != 3 or len(set(names)) != 3:
        raise ParameterError(
            f"a signal selection is three distinct signal names, got {names!r}; "
            f"valid names: {', '.join(SIGNAL_NAMES)}"
        )
    i, j, k = (SIGNAL_NAMES.index(n) for n in names)
    return i, j, k


def selection_rows(names: Sequence[str]) -> np.ndarray:
    """The rows of ``T`` for three signals: ``T_s`` with ``c = T_s @ x`` (Eq. 24).

    When the selection is independent, ``x = solve(T_s, c)`` recovers the positions.

    Parameters
    ----------
    names : Sequence[str]
        three distinct names from :data:`SIGNAL_NAMES`.

    Returns
    -------
    np.ndarray
        ``(3, 3)`` array.

    Raises
    ------
    ParameterError
        (a ``ValueError``) for an unknown name (with a suggestion and the
        valid names), a repeated name or not exactly three names.
    """
    return _T[list(_indices(names))].copy()


@cache
def _independent(idx: tuple[int, int, int]) -> bool:
    return bool(np.linalg.matrix_rank(_T[list(idx)]) == 3)


def is_independent(names: Sequence[str]) -> bool:
    """Whether three signals are linearly independent (rank-3 rows of ``T``, Eq. 24).

    Parameters
    ----------
    names : Sequence[str]
        three distinct names from :data:`SIGNAL_NAMES`, e.g. ``("a12", "a23", "a31")``.

    Returns
    -------
    bool
        True if the three signals determine ``x``.

    Raises
    ------
    ParameterError
        (a ``ValueError``) as :func:`selection_rows`.
    """
    return _independent(_indices(names))


def signal_selections() -> list[tuple[str, str, str]]:
    """All independent signal triples, in ``itertools.combinations`` order of the indices.

    Of the C(9, 3) = 84 triples, 16 are dependent: 4 in each of the three coordinate planes
    (e.g. any three of ``x1, x2, a12, e12``), the three differences (they sum to zero) and
    the three ``{a_ij, a_jk, e_ki}`` (``a12 - a23 = -e31/2`` and cyclic). That leaves 68.

    Returns
    -------
    list[tuple[str, str, str]]
        List of 68 name triples.
    """
    return [
        (SIGNAL_NAMES[i], SIGNAL_NAMES[j], SIGNAL_NAMES[k])
        for i, j, k in itertools.combinations(range(len(SIGNAL_NAMES)), 3)
        if _independent((i, j, k))
    ]
