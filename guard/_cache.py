"""numba's on-disk cache for this package, keyed by what the sources say, not where they lie.

numba's own cache locators key a compiled function by the absolute path of its file and that
file's modification time. Both break for a library that travels: every FMU instantiation
extracts ``guard`` to a fresh folder (new path), and a zip or copy does not keep the time, so
a cache compiled once could never be found again, and a host's first instantiation compiled
for 1-2 minutes. Here a function of ``guard`` is cached under

    <root>/<hash16>/guard-<cpu>/

with the stamp "hash of every ``guard/*.py``" (the folder per source version already rules
out a kernel compiled against an older callee, :func:`guard._numba_cache_per_source_version`),
so that any copy of the same sources finds the same cache. ``<cpu>`` is the CPU numba
compiles for: ``host`` (numba's default, this machine's own instruction set) or the name in
``NUMBA_CPU_NAME``. An FMU ships a cache compiled for ``generic`` (any x86-64: measured
within the noise of the host's code on the paper runs, docs/design.md §9) and seeds it here.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def source_hash(folder: str | os.PathLike = PACKAGE) -> str:
    """SHA-256 (hex) over the names and bytes of ``folder/*.py``, sorted by name."""
    h = hashlib.sha256()
    for p in sorted(Path(folder).glob("*.py")):
        h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()


def cpu_tag(cpu_name: str | None) -> str:
    """The folder suffix for the CPU numba compiles for (``host`` when not set)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in (cpu_name or "host"))


from numba.core import config as _config  # noqa: E402
from numba.core import caching as _caching  # noqa: E402
from numba.core.caching import _CacheLocator  # noqa: E402

# numba >= 0.59 names it CacheImpl (earlier _CacheImpl); its class list is the extension point
_CacheImpl = getattr(_caching, "CacheImpl", None) or getattr(_caching, "_CacheImpl")

#: Set by :func:`install`: the folder of this source version and the stamp of its files.
_where = {"dir": None, "stamp": None}


class ContentLocator(_CacheLocator):
    """numba cache locator for the functions of ``guard`` (and only those): the cache
    folder and freshness stamp of the module docstring."""

    def __init__(self, py_func, py_file):
        self._lineno = py_func.__code__.co_firstlineno
        self._path = os.path.join(_where["dir"], "guard-" + cpu_tag(_config.CPU_NAME))

    def get_cache_path(self):
        return self._path

    def get_source_stamp(self):
        return _where["stamp"]

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        if _where["dir"] is None or Path(py_file).resolve().parent != PACKAGE:
            return None
        self = cls(py_func, py_file)
        try:
            self.ensure_cache_path()
        except OSError:
            return None   # not writable: numba's own locators decide
        return self


def install(version_dir: str, stamp: str) -> None:
    """Cache ``guard``'s functions under ``version_dir`` with ``stamp`` as their freshness:
    :class:`ContentLocator` goes first among numba's locators."""
    _where["dir"], _where["stamp"] = version_dir, stamp
    if ContentLocator not in _CacheImpl._locator_classes:
        _CacheImpl._locator_classes.insert(0, ContentLocator)
