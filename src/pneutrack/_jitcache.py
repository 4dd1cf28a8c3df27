"""Keep numba's on-disk cache consistent across modules.

numba's cache of a compiled function is keyed on its own source file only. The simulator
loop (sim.py) inlines the plant (plant/kernels.py, which inlines plant/valves.py and the
constants of plant/packed.py) and the controller kernel (discrete.py), so an edit or
upgrade of one of them alone would leave sim.py's cached loop running the old plant.
On import, this module hashes the kernel sources with the numba version and, if the hash
differs from the one stamped in the package's ``__pycache__``, deletes the numba cache
files in every ``__pycache__`` of the package so they are rebuilt. A read-only
installation is left alone (numba then caches elsewhere and the same caveat applies).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

# Every source file with compiled code or constants compiled into it, relative to the package.
KERNEL_SOURCES = (
    "plant/packed.py",
    "plant/valves.py",
    "plant/kernels.py",
    "plant/equilibrium.py",
    "plant/calibration.py",
    "discrete.py",
    "sim.py",
)
_STAMP = "pneutrack-kernels.stamp"


def kernel_digest(package_dir: Path) -> str:
    """SHA-256 of the kernel sources and the numba version."""
    from importlib.metadata import version

    h = hashlib.sha256(version("numba").encode())
    for name in KERNEL_SOURCES:
        h.update((package_dir / name).read_bytes())
    return h.hexdigest()


def ensure_fresh(package_dir: Path | None = None) -> bool:
    """Drop stale numba cache files; return True if any were removed."""
    pkg = Path(__file__).parent if package_dir is None else package_dir
    cache = pkg / "__pycache__"
    stamp = cache / _STAMP
    try:
        digest = kernel_digest(pkg)
        if stamp.exists() and stamp.read_text() == digest:
            return False
        removed = False
        for d in pkg.rglob("__pycache__"):
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                f.unlink(missing_ok=True)
                removed = True
        cache.mkdir(exist_ok=True)
        tmp = cache / f"{_STAMP}.{id(digest)}.tmp"
        tmp.write_text(digest)
        tmp.replace(stamp)
        return removed
    except OSError:
        return False
