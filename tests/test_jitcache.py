"""The numba cache guard drops cached kernels when any kernel source changes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from pneutrack._jitcache import KERNEL_SOURCES, ensure_fresh


def _package(tmp_path: Path) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    for name in KERNEL_SOURCES:
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_text(f"# {name}\n")
    (pkg / "plant" / "__pycache__").mkdir()
    return pkg


def test_stale_cache_files_are_removed_once_per_source_change(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    cached = [
        pkg / "__pycache__" / "sim._loop-1.py311.nbi",
        pkg / "__pycache__" / "sim._loop-1.py311.1.nbc",
        pkg / "plant" / "__pycache__" / "kernels.plant_step-1.py311.nbi",  # a subpackage's
        pkg / "plant" / "__pycache__" / "kernels.plant_step-1.py311.1.nbc",
    ]
    for f in cached:
        f.write_bytes(b"x")
    assert ensure_fresh(pkg) is True  # no stamp yet: whatever is cached may be stale
    assert not any(f.exists() for f in cached)
    for f in cached:
        f.write_bytes(b"x")  # numba rebuilds its cache
    assert ensure_fresh(pkg) is False and all(f.exists() for f in cached)
    (pkg / "plant" / "kernels.py").write_text("# edited\n")  # another module's kernel changes
    assert ensure_fresh(pkg) is True and not any(f.exists() for f in cached)
    pyc = [pkg / "__pycache__" / "other.cpython-311.pyc", pkg / "plant" / "__pycache__" / "x.pyc"]
    for f in pyc:
        f.write_bytes(b"x")
    (pkg / "plant" / "valves.py").write_text("# edited\n")
    assert ensure_fresh(pkg) is False  # nothing numba cached since: nothing to remove
    assert all(f.exists() for f in pyc)  # bytecode is not numba's


def test_read_only_or_missing_sources_are_left_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert ensure_fresh(tmp_path / "nowhere") is False
    # A read-only install (site-packages owned by another user): deleting fails. Simulated
    # by unlink raising, since chmod does not stop root. Nothing raises, nothing is removed.
    pkg = _package(tmp_path)
    cached = pkg / "__pycache__" / "sim._loop-1.py311.nbi"
    cached.write_bytes(b"x")

    def refuse(self: Path, missing_ok: bool = False) -> None:
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "unlink", refuse)
    assert ensure_fresh(pkg) is False
    assert cached.exists() and not (pkg / "__pycache__" / "pneutrack-kernels.stamp").exists()


def test_every_module_with_compiled_code_is_hashed() -> None:
    """numba caches a caller with its callees compiled in, keyed on the caller's file only:
    a module with kernels missing from KERNEL_SOURCES would leave stale callers cached."""
    import pneutrack

    pkg = Path(pneutrack.__file__).parent
    compiled = {
        f.relative_to(pkg).as_posix() for f in pkg.rglob("*.py") if "@njit" in f.read_text()
    }
    assert compiled, "no compiled modules found"
    assert compiled <= set(KERNEL_SOURCES), compiled - set(KERNEL_SOURCES)


def test_numba_version_is_read_without_importing_numba_or_metadata() -> None:
    """The guard runs on ``import pneutrack``: it reads numba's version from its version
    file, the same string numba and its distribution metadata report."""
    code = (
        "import sys, pneutrack\n"
        "from pneutrack._jitcache import numba_version\n"
        "v = numba_version()\n"
        "print('numba' in sys.modules, 'importlib.metadata' in sys.modules)\n"
        "import numba; from importlib.metadata import version\n"
        "print(v == numba.__version__ == version('numba') == numba_version())\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.split() == ["False", "False", "True"], r.stderr
