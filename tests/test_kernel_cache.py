"""numba caches are dropped when a kernel source changes (pneuma_gym.kernel_cache)."""

from __future__ import annotations

import ast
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


def _uses_njit(tree: ast.Module) -> bool:
    """True if a module imports numba's ``njit`` or calls ``numba.njit``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == "numba" and any(
                alias.name == "njit" for alias in node.names):
            return True
        if (isinstance(node, ast.Attribute) and node.attr == "njit"
                and isinstance(node.value, ast.Name) and node.value.id == "numba"):
            return True
    return False


def _imports_kernel_cache_at_top(tree: ast.Module) -> bool:
    """True if the module body (not a function) imports ``pneuma_gym.kernel_cache``."""
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module == "pneuma_gym" and any(
                alias.name == "kernel_cache" for alias in node.names):
            return True
        if isinstance(node, ast.Import) and any(
                alias.name == "pneuma_gym.kernel_cache" for alias in node.names):
            return True
    return False


def test_every_kernel_module_imports_the_cache_check_itself() -> None:
    kernel_modules = []
    for path in sorted(kc.PACKAGE_DIR.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        if _uses_njit(tree):
            kernel_modules.append(path.relative_to(kc.PACKAGE_DIR).as_posix())
            assert _imports_kernel_cache_at_top(tree), (
                f"{path} defines numba kernels but does not import pneuma_gym.kernel_cache "
                "at its top: add `from pneuma_gym import kernel_cache  # noqa: F401`, so "
                "stale caches are dropped before its kernels load")
    assert "plant/valve.py" in kernel_modules and "rollout_kernel.py" in kernel_modules


def test_the_kernel_module_detector_sees_both_spellings() -> None:
    assert _uses_njit(ast.parse("from numba import njit, prange\n"))
    assert _uses_njit(ast.parse("import numba\nf = numba.njit(lambda x: x)\n"))
    assert not _uses_njit(ast.parse("import numba\nnumba.get_num_threads()\n"))
    assert _imports_kernel_cache_at_top(ast.parse("from pneuma_gym import cost, kernel_cache\n"))
    assert not _imports_kernel_cache_at_top(
        ast.parse("def f():\n    from pneuma_gym import kernel_cache\n"))


def test_the_heavy_files_run_first_and_exist() -> None:
    """conftest.HEAVY_FIRST names test files that exist (a renamed one would silently drop
    back into the order by name), and a collection is reordered to start with them."""
    import conftest

    tests = Path(__file__).resolve().parent
    for name in conftest.HEAVY_FIRST:
        assert (tests / name).is_file(), name

    class Item:
        def __init__(self, name: str) -> None:
            self.path = tests / name

    items = [Item(n) for n in ("test_a.py", "test_bench.py", "test_b.py", "test_fit.py",
                               "test_bench.py")]
    conftest.pytest_collection_modifyitems(items)
    assert [i.path.name for i in items] == ["test_fit.py", "test_bench.py", "test_bench.py",
                                            "test_a.py", "test_b.py"]
