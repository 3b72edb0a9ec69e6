"""Keep numba's on-disk caches consistent with the kernel sources.

numba stamps a cached function with the modification time and size of the file that
*defines* it. Our kernels inline functions from other files (``inline="always"``: the
right-hand side, the valve flows and the event logic end up inside the rollout kernels), so
after an edit to, say, ``plant/valve.py`` the cached closed-loop kernel in
``rollout_kernel.py`` would still load, with the old physics, silently. To rule that
out, importing this module hashes every module of the package that defines numba kernels
and, when the digest differs from the one stored with the caches, deletes the package's
numba cache files (``__pycache__/*.nbi``, ``*.nbc``); numba then recompiles on demand.

Every module that defines kernels imports this module at its top (``from pneuma_gym import
kernel_cache  # noqa: F401``), so the check has run before any kernel of the package can
be called and loaded from a cache (numba compiles or loads a kernel on its first call, not
when it is decorated), whichever module is imported first; modules without kernels
(``params.py``, ``plant/layout.py``) import nothing of this and hash nothing.
``tests/test_imports.py`` checks that no kernel module forgets the import.

Caches written elsewhere (``NUMBA_CACHE_DIR``) are outside the package and not checked:
set that variable only for an installation whose sources do not change.
"""

from __future__ import annotations

import contextlib
import hashlib
from pathlib import Path

import numpy as np

PACKAGE_DIR = Path(__file__).resolve().parent
STAMP_NAME = "kernel-sources.sha256"


def kernel_sources_digest(package: Path = PACKAGE_DIR) -> str:
    """Hash the sources of the kernel modules of a package.

    Parameters
    ----------
    package : pathlib.Path
        Package directory; every ``.py`` file under it whose text contains ``njit`` counts.

    Returns
    -------
    str
        Hex SHA-256 over the relative path and the bytes of each such file, in sorted
        path order.
    """
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text:
            h.update(path.relative_to(package).as_posix().encode())
            h.update(b"\0")
            h.update(text)
    return h.hexdigest()


def invalidate_stale_caches(package: Path = PACKAGE_DIR) -> bool:
    """Delete a package's numba cache files if its kernel sources changed.

    Parameters
    ----------
    package : pathlib.Path
        Package directory. The digest of :func:`kernel_sources_digest` is compared with
        the stamp ``package/__pycache__/kernel-sources.sha256`` and the stamp rewritten.

    Returns
    -------
    bool
        True if the stamp was missing or stale and the cache files (``*.nbi``, ``*.nbc``
        under any ``__pycache__``) were deleted, False if they were kept.

    Notes
    -----
    File-system errors (a read-only installation, a file that another process removed
    first) are ignored: numba recompiles whatever it cannot load.
    """
    digest = kernel_sources_digest(package)
    stamp = package / "__pycache__" / STAMP_NAME
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    for pattern in ("*.nbi", "*.nbc"):
        for cached in package.rglob(f"__pycache__/{pattern}"):
            with contextlib.suppress(OSError):
                cached.unlink()
    with contextlib.suppress(OSError):
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    return True


def kernel_array(a: np.ndarray) -> np.ndarray:
    """``a`` as the kernels take their input arrays: float64, C-contiguous and writable.

    numba compiles (and caches) a kernel once per argument type, and a read-only array is
    another type than a writable one: the scenarios' demand tables are read-only, the
    environments' buffers writable, so without this the largest kernel (the closed loop,
    about a minute to compile) was compiled twice. The kernels never write their inputs;
    a read-only or non-contiguous ``a`` is copied (an (N, 3) table: microseconds).

    Parameters
    ----------
    a : numpy.ndarray
        Any shape.

    Returns
    -------
    numpy.ndarray
        ``a`` itself where it already qualifies, else a copy.
    """
    return np.require(a, dtype=np.float64, requirements=("C", "W"))


invalidate_stale_caches()  # on import, before any kernel is called (so loaded from cache)
