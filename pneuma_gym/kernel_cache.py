"""Keep numba's on-disk caches consistent with the kernel sources.

numba stamps a cached function with the modification time and size of the file that
*defines* it. Our kernels inline functions from other files (``inline="always"``: the
right-hand side, the valve flows and the event logic end up inside the rollout kernels), so
after an edit to, say, ``plant/valve.py`` the cached closed-loop kernel in
``rollout_kernel.py`` would still load, with the old physics, silently. To rule that
out, ``import pneuma_gym`` (which imports this module first) hashes every module of the
package that defines numba kernels and, when the digest differs from the one stored with
the caches, deletes the package's numba cache files (``__pycache__/*.nbi``, ``*.nbc``)
first; numba then recompiles on demand.

Caches written elsewhere (``NUMBA_CACHE_DIR``) are outside the package and not checked:
set that variable only for an installation whose sources do not change.
"""

from __future__ import annotations

import contextlib
import hashlib
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
STAMP_NAME = "kernel-sources.sha256"


def kernel_sources_digest(package: Path = PACKAGE_DIR) -> str:
    """SHA-256 over the path and text of every ``.py`` file under ``package`` that uses
    numba's ``njit`` (hex string)."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text:
            h.update(path.relative_to(package).as_posix().encode())
            h.update(b"\0")
            h.update(text)
    return h.hexdigest()


def invalidate_stale_caches(package: Path = PACKAGE_DIR) -> bool:
    """Delete ``package``'s numba cache files if the kernel sources changed since they
    were written; returns True if it did. Errors (a read-only installation, a file that
    another process removed first) are ignored: numba recompiles what it cannot load."""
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


invalidate_stale_caches()  # on import, before any kernel is called (so loaded from cache)
