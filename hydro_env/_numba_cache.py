"""Keep numba's on-disk cache honest across edits of the package.

numba keys the cached machine code of a file's functions on that file's own modification time and
size. Code compiled into it from *other* modules is not tracked: a layout constant (layout.py), an
inlined law or a callee's signature can change while the cached code of an unchanged file keeps
the old one, which gives wrong numbers or a crash after an update. Here every file of the project's
packages is keyed on a hash of all hydro_env sources (plus the file's own stamp), so any edit of
the package recompiles what depends on it. Installed before any compiled function is defined
(hydro_env/__init__.py).
"""
from __future__ import annotations

import hashlib
import os

from numba.core import caching

_PKG_DIR = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_PKG_DIR)
# the project's packages whose compiled code may inline hydro_env's
_COVERED = tuple(os.path.join(_ROOT, p) + os.sep for p in ("hydro_env", "monitors", "evaluate", "train"))
_stamp: str | None = None


def sources_hash(directory: str) -> str:
    """SHA-1 over the relative paths and contents of every .py file under ``directory``."""
    h = hashlib.sha1()
    for root, dirs, files in os.walk(directory):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(root, name)
                h.update(os.path.relpath(path, directory).encode())
                with open(path, "rb") as fh:
                    h.update(fh.read())
    return h.hexdigest()


def package_stamp() -> str:
    global _stamp
    if _stamp is None:
        _stamp = sources_hash(_PKG_DIR)
    return _stamp


def _stamped(base):
    class PackageStampedLocator(base):
        def get_source_stamp(self):
            return (package_stamp(), super().get_source_stamp())

        @classmethod
        def from_function(cls, py_func, py_file):
            if not os.path.abspath(py_file).startswith(_COVERED):
                return None
            return super().from_function(py_func, py_file)

    PackageStampedLocator.__name__ = f"PackageStamped{base.__name__}"
    return PackageStampedLocator


def install() -> None:
    """Put the stamped locators first in numba's list (idempotent)."""
    classes = caching.CacheImpl._locator_classes
    if any(getattr(c, "__name__", "").startswith("PackageStamped") for c in classes):
        return
    bases = [c for c in (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                         caching.UserWideCacheLocator) if c in classes]
    classes[:0] = [_stamped(b) for b in bases]
