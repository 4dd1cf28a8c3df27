"""The numba cache guard drops cached kernels when any kernel source changes."""

from __future__ import annotations

from pathlib import Path

import pytest

from pneutrack._jitcache import KERNEL_SOURCES, ensure_fresh


def _package(tmp_path: Path) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    for name in KERNEL_SOURCES:
        (pkg / name).write_text(f"# {name}\n")
    return pkg


def test_stale_cache_files_are_removed_once_per_source_change(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    cached = [
        pkg / "__pycache__" / "sim._loop-1.py311.nbi",
        pkg / "__pycache__" / "sim._loop-1.py311.1.nbc",
    ]
    for f in cached:
        f.write_bytes(b"x")
    assert ensure_fresh(pkg) is True  # no stamp yet: whatever is cached may be stale
    assert not any(f.exists() for f in cached)
    for f in cached:
        f.write_bytes(b"x")  # numba rebuilds its cache
    assert ensure_fresh(pkg) is False and all(f.exists() for f in cached)
    (pkg / "plant.py").write_text("# plant.py, edited\n")  # another module's kernel changes
    assert ensure_fresh(pkg) is True and not any(f.exists() for f in cached)
    (pkg / "__pycache__" / "other.cpython-311.pyc").write_bytes(b"x")
    assert ensure_fresh(pkg) is False
    assert (pkg / "__pycache__" / "other.cpython-311.pyc").exists()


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
