"""Keep numba's on-disk cache consistent across modules.

numba's cache of a compiled function is keyed on its own source file only. The simulator
loop (sim.py) holds the plant compiled into it (plant/kernels.py, which inlines
plant/valves.py and the constants of plant/packed.py) and the machine code of the
controller kernel (discrete.py) it calls, linked into its cache entry, so an edit or
upgrade of one of them alone would leave sim.py's cached loop running the old plant.
On import of the package, :func:`ensure_fresh` hashes the kernel sources with the numba
version (:func:`numba_version`, read without importing numba) and, if the hash
differs from the one stamped in the package's ``__pycache__``, deletes the numba cache
files in every ``__pycache__`` of the package so they are rebuilt. A read-only
installation is left alone (numba then caches elsewhere and the same caveat applies).
"""

from __future__ import annotations

import hashlib
import re
import sys
from pathlib import Path

# Every source file with compiled code or constants compiled into it, relative to the package
# (a test checks that every file using numba's njit is listed).
KERNEL_SOURCES = (
    "iso6358.py",
    "plant/packed.py",
    "plant/valves.py",
    "plant/kernels.py",
    "shaping.py",
    "friction.py",
    "discrete.py",
    "sensors.py",
    "sampled.py",
    "sim.py",
    "identify/model.py",
)
_STAMP = "pneutrack-kernels.stamp"


def numba_version() -> str:
    """numba's version string, without importing numba or importlib.metadata if possible.

    ``numba.__version__`` if numba is already imported; otherwise the version recorded in
    numba's ``_version.py`` (versioneer's ``version_json``), read as text next to the
    package that ``importlib.util.find_spec`` locates; ``importlib.metadata`` (~80 ms to
    import) only as a last resort. All three give the same string for one installation,
    so the digest does not depend on the import order.
    """
    mod = sys.modules.get("numba")
    if mod is not None:
        return str(mod.__version__)
    from importlib.util import find_spec

    spec = find_spec("numba")
    if spec is not None and spec.origin is not None:
        try:
            text = (Path(spec.origin).parent / "_version.py").read_text(encoding="utf-8")
        except OSError:
            text = ""
        m = re.search(r'"version":\s*"([^"]+)"', text)
        if m:
            return m.group(1)
    from importlib.metadata import version

    return version("numba")


def kernel_digest(package_dir: Path) -> str:
    """SHA-256 of the kernel sources and the numba version."""
    h = hashlib.sha256(numba_version().encode())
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
