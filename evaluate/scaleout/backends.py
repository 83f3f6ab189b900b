"""Execution backends: map a function over work items (chunks of scenario dicts, campaign shards) on
this machine's cores or on a Ray cluster, behind one interface.

>>> with get_backend("local", jobs=1) as be:
...     be.map(abs, [-1, 2, -3])
[1, 2, 3]

* ``local``: a :class:`concurrent.futures.ProcessPoolExecutor` of ``jobs`` processes (the default,
  no extra install); ``jobs=1`` (or a single item) runs in this process.
* ``ray``: Ray tasks, one per item (``pip install -e '.[ray]'``). Ray is imported only here, only
  when this backend is asked for. ``address`` None starts a local Ray instance with ``jobs`` CPUs
  (or reuses the one this process already started with ``ray.init``); ``"auto"`` joins the
  cluster this machine belongs to (``ray start --head`` / ``ray start --address``);
  ``"ray://host:10001"`` connects through Ray Client. ``runtime_env`` (a dict, passed to
  ``ray.init``) ships the code or installs packages on the workers (docs/scaleout.md).

Both call ``fn(item)`` and return results in item order (:meth:`Backend.map`), or yield
``(index, result)`` as items finish (:meth:`Backend.imap`), so a caller can write each result as
soon as it exists. ``fn`` must be a module-level function importable on the workers: the result
depends only on the item, never on the backend or the number of workers.
"""
from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Iterable, Iterator, Sequence

BACKENDS = ("local", "ray")
RAY_MISSING = "the ray backend needs Ray: install the ray extra: pip install -e '.[ray]'"


class BackendUnavailable(ImportError):
    """The backend asked for is not installed."""


def check_backend(name: str) -> str:
    if name not in BACKENDS:
        raise ValueError(f"backend = {name!r} is not allowed; allowed: {list(BACKENDS)}")
    return name


class Backend:
    """``map(fn, items) -> list`` in item order; ``imap(fn, items)`` yields ``(index, result)`` as
    items complete; ``workers`` is the parallelism it runs with. Use as a context manager."""

    name = "base"
    workers = 1

    def imap(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], progress: Callable[[int, int], None] | None = None
            ) -> list:
        items = list(items)
        out: list = [None] * len(items)
        for k, (i, r) in enumerate(self.imap(fn, items)):
            out[i] = r
            if progress:
                progress(k + 1, len(items))
        return out

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _mp_context():
    """fork (cheap: the children inherit the loaded numba code), unless this process runs a Ray
    driver: forking its gRPC threads' locks is unsafe, so then a forkserver."""
    import multiprocessing as mp
    import sys
    ray = sys.modules.get("ray")
    if ray is not None and getattr(ray, "is_initialized", lambda: False)():
        return mp.get_context("forkserver")
    return None


def _die_with_parent() -> None:
    """Pool worker start-up: on Linux, end with the driver even when it is killed (SIGKILL leaves no
    time to stop the pool; the workers would otherwise wait on their queue forever)."""
    import sys
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - best effort
        pass


class LocalBackend(Backend):
    """A process pool of ``jobs`` workers on this machine (default: all cores)."""

    name = "local"

    def __init__(self, jobs: int | None = None):
        if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
            raise ValueError(f"jobs must be an integer >= 1 (or None for all cores), got {jobs!r}")
        self.workers = jobs or os.cpu_count() or 1
        self._pool: ProcessPoolExecutor | None = None

    def imap(self, fn, items):
        items = list(items)
        if self.workers <= 1 or len(items) <= 1:
            for i, it in enumerate(items):
                yield i, fn(it)
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=_mp_context(),
                                             initializer=_die_with_parent)
        pending = {}
        todo = iter(enumerate(items))
        limit = 2 * self.workers  # bounded in flight: a million items are not all pickled at once
        try:
            for i, it in todo:
                pending[self._pool.submit(fn, it)] = i
                if len(pending) >= limit:
                    break
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=pending.get):
                    i = pending.pop(f)
                    yield i, f.result()
                for i, it in todo:
                    pending[self._pool.submit(fn, it)] = i
                    if len(pending) >= limit:
                        break
        finally:
            for f in pending:
                f.cancel()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def import_ray():
    try:
        import ray
    except ImportError as exc:
        raise BackendUnavailable(RAY_MISSING) from exc
    return ray


def ensure_ray(jobs: int | None = None, address: str | None = None, runtime_env: dict | None = None) -> bool:
    """Connect to Ray unless this process already is: ``address`` None starts a local instance
    with ``jobs`` CPUs (default all cores), else joins that cluster. True if this call started it
    (then it is the caller's to shut down)."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
    if runtime_env:
        kw["runtime_env"] = runtime_env
    if address:
        ray.init(address=address, **kw)
    else:
        # "local": a new instance, even when a `ray start` cluster runs on this machine
        ray.init(address="local", num_cpus=jobs or os.cpu_count() or 1, **kw)
    return True


class RayBackend(Backend):
    """Ray tasks (one CPU each) over a local instance or a cluster, see the module docstring."""

    name = "ray"

    def __init__(self, jobs: int | None = None, address: str | None = None, runtime_env: dict | None = None):
        ray = self.ray = import_ray()
        self._started = ensure_ray(jobs, address, runtime_env)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, cpus if jobs is None or address else min(jobs, cpus))
        self._remote = {}

    def imap(self, fn, items):
        try:
            yield from self._imap(fn, items)
        except Exception as exc:  # noqa: BLE001 - re-raised, with the fix when the workers lack the code
            if "No module named" in str(exc):
                raise ImportError(f"the Ray workers cannot import this project ({str(exc).strip().splitlines()[-1]}): "
                                  f"install it on every node (pip install -e '.[ray]' from the same checkout) or "
                                  f"ship it with the job (--ship-code, runtime_env py_modules; docs/scaleout.md)"
                                  ) from exc
            raise

    def _imap(self, fn, items):
        ray = self.ray
        items = list(items)
        rf = self._remote.get(fn)
        if rf is None:
            rf = self._remote[fn] = ray.remote(num_cpus=1, max_retries=3)(fn)
        limit = 2 * self.workers
        pending: dict = {}
        todo = iter(enumerate(items))
        try:
            for i, it in todo:
                pending[rf.remote(it)] = i
                if len(pending) >= limit:
                    break
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    i = pending.pop(ref)
                    yield i, ray.get(ref)
                for i, it in todo:
                    pending[rf.remote(it)] = i
                    if len(pending) >= limit:
                        break
        finally:
            for ref in pending:
                try:
                    ray.cancel(ref)
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass

    def close(self):
        if self._started and self.ray.is_initialized():
            self.ray.shutdown()
        self._started = False


def get_backend(name: str = "local", jobs: int | None = None, address: str | None = None,
                runtime_env: dict | None = None) -> Backend:
    """The backend called ``name`` (``local`` | ``ray``). ``address`` and ``runtime_env`` are Ray's."""
    check_backend(name)
    if name == "local":
        if address:
            raise ValueError(f"address = {address!r} applies to backend 'ray' only (allowed backends: "
                             f"{list(BACKENDS)})")
        return LocalBackend(jobs)
    return RayBackend(jobs, address, runtime_env)


def map_items(fn: Callable, items: Iterable, backend: str = "local", jobs: int | None = None,
              address: str | None = None) -> list:
    """One-shot ``get_backend(...).map(fn, items)``."""
    with get_backend(backend, jobs, address) as be:
        return be.map(fn, list(items))


NUMBA_CACHE_ON_WORKERS = "/tmp/hydro-omf-numba-cache"


def ship_code_runtime_env(pip: list[str] | None = None) -> dict:
    """A Ray ``runtime_env`` that uploads this checkout's packages (hydro_env, monitors, evaluate,
    train) to every worker, without local build products, and gives numba a per-node cache folder
    that outlives the job (the first task on a node compiles, later jobs load). ``pip``: packages
    to install in the workers' environment as well (e.g. ["numba>=0.59", "gymnasium>=1.0"]) when
    the cluster's image lacks them (slow: a virtualenv per job)."""
    import importlib
    mods = []
    for name in ("hydro_env", "monitors", "evaluate", "train"):
        try:
            mods.append(os.path.dirname(importlib.import_module(name).__file__))
        except ImportError:
            continue
    env = {"py_modules": mods, "excludes": ["__pycache__", "*.pyc", "*.nbi", "*.nbc"],
           "env_vars": {"NUMBA_CACHE_DIR": NUMBA_CACHE_ON_WORKERS}}
    if pip:
        env["pip"] = list(pip)
    return env
