"""The output directory of a reproduction: which ``OUT`` may be replaced, and the swap.

The rule (docs/reproduce.md):

* ``OUT`` may be missing, an empty directory, or a *previous reproduction*: a directory
  whose top-level ``metrics.json`` is a reproduction's summary (a JSON object with ``runs``
  and ``claims``, what :func:`pneutrack.reproduce.summary.summarize` gives) and whose other
  files are all files a reproduction writes (:func:`foreign_files`). Anything else, a
  regular file or a directory holding files of its own, is refused before anything is
  written; there is no ``--force``: nothing unknown is ever deleted.
* The new tree is built in a staging directory beside ``OUT`` (``OUT.staging-XXXXXXXX``, on
  the same filesystem, so the renames are atomic). Only when the whole reproduction has
  succeeded is it swapped in: the previous tree is renamed aside (``OUT.old-XXXXXXXX``),
  the new one renamed to ``OUT``, the old one removed. A reproduction that fails or is
  interrupted removes its staging directory and leaves ``OUT`` as it was, so old and new
  results are never mixed.

:func:`check_out` only reads; :func:`staged` is the context manager that runs the swap.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pneutrack.errors import ParameterError

__all__ = ["SUMMARY", "check_out", "foreign_files", "is_reproduction", "staged"]

SUMMARY = "metrics.json"
"""The top-level file that marks a directory as a previous reproduction."""

_TOP_FILES = frozenset({SUMMARY, "summary.md", "report.html"})
_FIGURES = ("png", "svg")
OVERLAY, CONTROLLERS, DECOUPLING, ROBUSTNESS, FRICTION = (
    "overlay", "controllers", "decoupling", "robustness", "friction",
)  # fmt: skip
"""Stems of the figures a reproduction writes one level down: ``OUT/<scenario>/overlay``,
``OUT/figures/<the others>``. The writers (:mod:`pneutrack.reproduce.execution`) name
their files by these constants, so the files a reproduction may replace are the ones it
writes (the friction figure was once written but missing here)."""
FIGURE_STEMS = (OVERLAY, CONTROLLERS, DECOUPLING, ROBUSTNESS, FRICTION)
_SCENARIO_FILES = frozenset(f"{stem}.{ext}" for stem in FIGURE_STEMS for ext in _FIGURES)
_RUN_FILES = frozenset(
    {"rig.toml", "scenario.toml", "controller.json", "log.csv", "manifest.json", "metrics.json"}
    | {f"figure.{ext}" for ext in _FIGURES}
    | {"report.html"}  # `pneutrack report OUT/<scenario>/<controller>` writes it
)
_SUMMARY_MAX_BYTES = 1 << 26  # a summary of 32 runs is about 200 kB
_ALLOWED = "a new path, an empty directory, or a previous reproduction"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_DIR_MODE = 0o777 & ~_umask()


def is_reproduction(d: Path) -> bool:
    """True when ``d/metrics.json`` is a reproduction's summary (reads it leniently)."""
    p = d / SUMMARY
    try:
        if not p.is_file() or p.stat().st_size > _SUMMARY_MAX_BYTES:
            return False
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and isinstance(data.get("runs"), list) and "claims" in data


def _ours(name: str, allowed: frozenset[str]) -> bool:
    # A file of ``allowed``, or the temporary file of an atomic write a kill left behind
    # (pneutrack.results.atomic_write_bytes: ".NAME.XXXXXXXX.tmp").
    return name in allowed or (name.startswith(".") and name.endswith(".tmp"))


def foreign_files(d: Path) -> list[str]:
    """Entries under ``d`` (relative paths, sorted) that no reproduction writes.

    A reproduction writes ``metrics.json``, ``summary.md`` and ``report.html`` at the top,
    figures (``overlay``, ``controllers``, ``decoupling``, ``robustness``, ``friction``; PNG
    or SVG) one level down, and run directories (:mod:`pneutrack.results` plus
    ``metrics.json`` and ``figure.*``) two levels down (and ``report.html``, which
    ``pneutrack report`` writes into a run directory). Symbolic links and anything deeper
    are foreign.
    """
    found: list[str] = []
    levels = (_TOP_FILES, _SCENARIO_FILES, _RUN_FILES)
    for root, dirs, files in os.walk(d):
        rel = Path(root).relative_to(d)
        depth = len(rel.parts)
        for name in sorted(dirs):
            if depth >= 2 or os.path.islink(os.path.join(root, name)):
                found.append(str(rel / name))
                dirs.remove(name)
        for name in files:
            if os.path.islink(os.path.join(root, name)) or not _ours(name, levels[depth]):
                found.append(str(rel / name))
    return sorted(found)


def check_out(out: str | Path) -> Path:
    """Refuse an ``out`` a reproduction may not replace (module docstring); reads only.

    Returns the directory to write, symbolic links resolved.

    Raises
    ------
    ParameterError
        ``out`` is a file, a non-empty directory that is not a previous reproduction, a
        previous reproduction holding files of its own, or the current directory (or
        holds it).
    """
    shown = str(out)
    if not shown.strip():
        raise ParameterError("an empty output path: name the directory to write")
    final = Path(os.path.realpath(out))
    cwd = Path(os.path.realpath(os.getcwd()))
    if final == cwd or final in cwd.parents:
        raise ParameterError(
            f"--out {shown!r} is the current directory or holds it: the reproduction "
            "replaces --out as a whole; give a directory below or beside it"
        )
    if not os.path.lexists(final):
        return final
    if not final.is_dir():
        raise ParameterError(f"--out {shown!r} is not a directory: allowed {_ALLOWED}")
    try:
        with os.scandir(final) as entries:
            empty = next(entries, None) is None
    except OSError as exc:
        raise ParameterError(f"--out {shown!r} cannot be read: {exc.strerror}") from None
    if empty:
        return final
    if not is_reproduction(final):
        runs = any(final.glob("*/*/manifest.json"))
        hint = (
            " (it holds run directories but no summary: an unfinished reproduction of an "
            "earlier version? remove it)"
            if runs
            else ""
        )
        raise ParameterError(
            f"--out {shown!r} is a non-empty directory that holds no previous reproduction "
            f"(no summary {SUMMARY}){hint}: allowed {_ALLOWED}; nothing is written into "
            "other directories (there is no --force)"
        )
    foreign = foreign_files(final)
    if foreign:
        more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        raise ParameterError(
            f"--out {shown!r} is a previous reproduction that also holds files it did not "
            f"write ({', '.join(foreign[:3])}{more}): replacing it would delete them; move "
            "them out or give another directory"
        )
    return final


def _missing_ancestors(p: Path) -> list[Path]:
    """The ancestors of ``p`` that do not exist, deepest first."""
    missing = []
    for a in p.parents:
        if os.path.lexists(a):
            break
        missing.append(a)
    return missing


@contextmanager
def staged(out: str | Path) -> Iterator[Path]:
    """A fresh staging directory beside ``out``, swapped in when the block succeeds.

    On an exception (KeyboardInterrupt included) the staging directory, and any parent
    directory created for it, are removed and ``out`` is left as it was.

    Raises
    ------
    ParameterError
        From :func:`check_out`, before anything is written; or when ``out`` changed while
        the reproduction ran, or the swap failed (the message names where the new, complete
        tree is).
    """
    final = check_out(out)
    created = _missing_ancestors(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f"{final.name}.staging-", dir=final.parent))
    try:
        os.chmod(stage, _DIR_MODE)  # mkdtemp's 0700 is for a temporary, not a result
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        for a in created:
            try:
                a.rmdir()
            except OSError:
                break
        raise
    _swap(stage, out)


def _swap(stage: Path, out: str | Path) -> None:
    """Rename the previous tree aside, ``stage`` to ``out``, and remove the previous tree."""
    try:
        final = check_out(out)  # again: something may have been put there meanwhile
    except ParameterError as exc:
        raise ParameterError(f"{exc}; the new reproduction is complete in {str(stage)!r}") from None
    aside: Path | None = None
    try:
        if os.path.lexists(final):
            aside = stage.with_name(stage.name.replace(".staging-", ".old-", 1))
            os.rename(final, aside)
        try:
            os.rename(stage, final)
        except OSError:
            if aside is not None:
                os.rename(aside, final)
            raise
    except OSError as exc:
        raise ParameterError(
            f"cannot move the new reproduction into --out {str(out)!r}: {exc.strerror}; it "
            f"is complete in {str(stage)!r}"
        ) from None
    if aside is not None:
        try:
            shutil.rmtree(aside)
        except OSError as exc:
            raise ParameterError(
                f"the new reproduction is in {str(out)!r}, but the previous one could not be "
                f"removed from {str(aside)!r}: {exc.strerror}"
            ) from None
