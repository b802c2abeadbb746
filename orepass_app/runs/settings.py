"""How many runs are run: one settings object, built once and handed to whatever runs ensembles.

Where the runs go (a local process pool of `workers`, or a Dask cluster at `address`), the cache
of finished runs, and the user effect files: the parent loads them, every worker loads them
again before its first run, and their content is part of each run's cache key. Nothing of this
lives in a module-level variable: two settings objects in one process do not see each other.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

EXECUTORS = ("local", "dask")


DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")


def check_dask_address(address: str) -> str:
    """A Dask scheduler address as `[scheme://]host:port`, checked as the settings are made:
    `localhost` (no port) or `http://x` (the dashboard's scheme) would otherwise surface as
    a ValueError traceback from distributed, and only after a command had deleted its
    earlier output."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    host, colon, port = rest.rpartition(":")
    example = "e.g. tcp://127.0.0.1:8786"
    if scheme not in DASK_SCHEMES:
        raise InputError("", "--address", f"'{address}': the scheme {scheme}:// is not a Dask "
                                          f"scheduler's (one of {', '.join(DASK_SCHEMES)}; "
                                          f"{example})")
    if scheme == "inproc":
        return address
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError("", "--address", f"'{address}' is not host:port with a port in "
                                          f"1-65535 ({example})")
    return address


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class RunSettings:
    workers: int = 0                    # worker processes; 0 = one per core, 1 = this process
    executor: str = "local"             # local | dask
    address: str | None = None          # the Dask scheduler, with executor "dask"
    cache: object = None                # a cache.RunCache, or None: every run computed afresh
    effect_modules: tuple[str, ...] = ()    # user effect files (absolute paths), loaded
    # how the local pool starts its workers: None = Python's default for the platform (fork
    # on Linux before 3.14, spawn on macOS and Windows); "spawn" / "forkserver" / "fork"
    start_method: str | None = None

    def __post_init__(self) -> None:
        if self.executor not in EXECUTORS:
            raise InputError("", "--executor", f"'{self.executor}' is not one of "
                                               f"{', '.join(EXECUTORS)}")
        if self.executor == "dask" and not self.address:
            raise InputError("", "--address", "missing: --executor dask needs the scheduler's "
                                              "address, e.g. tcp://127.0.0.1:8786")
        if self.executor == "local" and self.address:
            raise InputError("", "--address", "only with --executor dask")
        if self.executor == "dask":
            check_dask_address(self.address)
        if self.start_method is not None:
            import multiprocessing

            methods = multiprocessing.get_all_start_methods()
            if self.start_method not in methods:
                raise InputError("", "start_method", f"{self.start_method!r} is not one of "
                                                     f"{', '.join(methods)} on this platform")

    @property
    def processes(self) -> int:
        return self.workers or default_workers()

    @classmethod
    def from_options(cls, *, workers: int = 0, executor: str = "local",
                     address: str | None = None, use_cache: bool = True,
                     effect_modules=()) -> "RunSettings":
        """From the command line's options: checks them, loads the user effect files (they
        register their effects in this process) and opens the default cache."""
        from ..effects import load_effect_modules
        from .cache import RunCache

        settings = cls(workers=workers, executor=executor, address=address,
                       cache=RunCache() if use_cache else None)    # options checked first
        return dataclasses.replace(settings,
                                   effect_modules=load_effect_modules(effect_modules or ()))
