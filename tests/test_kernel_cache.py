"""numba caches are dropped when a kernel source changes (pneuma_gym.kernel_cache)."""

from __future__ import annotations

from pathlib import Path

from pneuma_gym import kernel_cache as kc


def _package(tmp_path: Path) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    (pkg / "kern.py").write_text("from numba import njit\n@njit\ndef f(x):\n    return x\n")
    (pkg / "sub" / "flow.py").write_text("from numba import njit\n")
    (pkg / "plain.py").write_text("X = 1\n")
    return pkg


def _cache_files(pkg: Path) -> list[Path]:
    files = [pkg / "__pycache__" / "kern.f-3.py311.nbi", pkg / "sub" / "__pycache__" / "a.nbc"]
    for f in files:
        f.write_bytes(b"cached")
    return files


def test_caches_survive_unchanged_sources_and_go_when_a_kernel_source_changes(
        tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    files = _cache_files(pkg)
    assert kc.invalidate_stale_caches(pkg)  # no stamp yet: caches of unknown sources go
    assert not any(f.exists() for f in files)
    files = _cache_files(pkg)
    assert not kc.invalidate_stale_caches(pkg)  # same sources: kept
    assert all(f.exists() for f in files)
    (pkg / "plain.py").write_text("X = 2\n")  # no kernels in it: irrelevant
    assert not kc.invalidate_stale_caches(pkg)
    assert all(f.exists() for f in files)
    (pkg / "sub" / "flow.py").write_text("from numba import njit\n# edited\n")
    assert kc.invalidate_stale_caches(pkg)  # a kernel module changed: every cache goes
    assert not any(f.exists() for f in files)
    assert (pkg / "kern.py").exists()  # sources untouched


def test_the_installed_package_is_stamped_with_its_current_sources() -> None:
    stamp = kc.PACKAGE_DIR / "__pycache__" / kc.STAMP_NAME
    assert stamp.read_text() == kc.kernel_sources_digest()
