"""Keep numba's on-disk kernel cache consistent with the sources.

numba stamps a cached function with its own file only: a kernel that calls a
compiled function of another module (every generic kernel calls a terrain
kind's primitives) keeps its old machine code when that other module changes.
So the cache of the whole package is dropped whenever any source that can
hold compiled code changes: at import, a hash of those sources is compared
with the one stored beside the cache (beside the sources, or in
``NUMBA_CACHE_DIR`` when that is set), and on a mismatch the package's cache
files are removed. A source holds compiled code only if it uses numba or the
package's kernel decorators (kernels capture globals from their own module,
and call only compiled functions, which live in such modules), so editing a module without numba
(the scenario loader, the world, the exports) keeps the compiled kernels.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_PKG = Path(__file__).resolve().parent
_STAMP = "acoplan-kernels.stamp"


def _sources() -> list[Path]:
    return sorted(p for p in _PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _compiled_sources() -> list[Path]:
    marks = (b"numba", b"generic_kernel", b"njit")
    return [p for p in _sources() if any(m in p.read_bytes() for m in marks)]


def sources_hash() -> str:
    h = hashlib.sha256()
    for p in _compiled_sources():
        h.update(str(p.relative_to(_PKG)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:20]


def _cache_dirs() -> list[Path]:
    """Where numba caches the package's kernels: beside each source folder (``__pycache__``), or, with
    ``NUMBA_CACHE_DIR`` set, in that folder's subfolder for it (numba's ``_UserProvidedCacheLocator``:
    ``<dir name>_<sha1 of the folder's path>``)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    # numba names the folder from the module's path as imported (abspath, symlinks kept), not the resolved one
    raw = Path(os.path.dirname(os.path.abspath(__file__)))
    dirs = []
    for d in sorted({p.parent for p in _sources()}):
        if user:
            here = raw / d.relative_to(_PKG)
            sub = here.name + "_" + hashlib.sha1(str(here).encode()).hexdigest()
            dirs.append(Path(user) / sub)
        else:
            dirs.append(d / "__pycache__")
    return dirs


def drop_cache() -> None:
    """Remove the package's numba cache files (where numba keeps them, :func:`_cache_dirs`)."""
    for cache in _cache_dirs():
        if cache.is_dir():
            for f in cache.iterdir():
                if f.suffix in (".nbi", ".nbc"):
                    f.unlink(missing_ok=True)


def ensure_fresh() -> None:
    """Remove the package's numba cache files if the sources changed since they were written. The stamp
    lives with the cache (with ``NUMBA_CACHE_DIR``, there: an outside audit found a cache there never
    dropped, and the stamp written into the source tree)."""
    try:
        digest = sources_hash()
        stamp_dir = _cache_dirs()[0]  # (the package's own folder comes first: sorted)
        stamp = stamp_dir / _STAMP
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return
        drop_cache()
        stamp_dir.mkdir(exist_ok=True)
        tmp = stamp.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(digest + "\n")
        os.replace(tmp, stamp)
    except OSError:
        # a read-only install: numba then caches in its user-wide directory, keyed the same way
        pass
