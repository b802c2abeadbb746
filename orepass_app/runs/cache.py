"""Finished runs on disk, keyed by everything that determines them, so no work is done twice.

The key is a SHA-256 of: the scenario's content (every section, its effects and parameters;
not the file's path), the seed, the flow-time cap, the orepass version and a digest of its
source files (a changed engine never reuses old runs, even before the version is bumped), the
pymunk / Chipmunk and numpy versions (another pymunk release gives other trajectories), and
the content of the run settings' user effect files (--effects-module). Change any of them and
the key changes.

Each entry is one file `<dir>/<key[:2]>/<key>.run`: a magic line, the HMAC-SHA256 of the key
and the payload under the user's secret (runs/cache_key.py: a file outside the cache, mode
0600), then the payload. The payload is data, never code: UTF-8 JSON of the RunResult's fields
(its series are JSON lists of numbers), read back with `json.loads` and checked field by field,
so a forged entry can at worst be rejected, never execute anything (a pickle could). One that
is truncated, altered, signed with another key, stored under another key's name or does not
parse is recomputed, never used. It is written to a temporary name and renamed, so a reader
never sees half a file. The directory is `$OREPASS_CACHE_DIR`, else `~/.cache/orepass`,
created with mode 0700.

A cache that cannot be used (a read-only folder, a file where the folder should be, a full
disk, no key) never stops a study: the first failure prints one warning on stderr and the runs
go on uncached.

Because finished runs are kept as they finish, an interrupted compare, diagnose or calibrate
started again reruns only what had not finished: that is how they resume.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import json
import os
import sys
from pathlib import Path

from .. import __version__
from ..recording.atomic import write_bytes_atomic
from .cache_key import CacheKeyError, load_key

MAGIC = b"OREPASS-RUN-2\n"          # 2: JSON signed with HMAC-SHA256 (1 was a pickle + SHA-256)
CACHE_ENV = "OREPASS_CACHE_DIR"


def default_dir() -> Path:
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "orepass"


def _file_digest(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


_CODE_DIGEST: list[str] = []
# what decides a run's result: the engine, the effects, what they import from the package
# (errors, paths, TOML, the shipped scenarios' folder) and the job runner. Not the CLI, the
# study layer, the recordings or the docs: an edit there must not throw away every cached run.
RESULT_CODE = ("engine", "effects", "errors.py", "paths.py", "tomlfile.py", "shipped.py",
               "__init__.py", "runs/job.py")


def result_code_files() -> list[Path]:
    root = Path(__file__).resolve().parent.parent      # the orepass_app package
    files: list[Path] = []
    for part in RESULT_CODE:
        p = root / part
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    return files


def code_digest() -> str:
    """SHA-256 over the .py files that decide a run's result (RESULT_CODE; once per
    process)."""
    if not _CODE_DIGEST:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent.parent
        for f in result_code_files():
            h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
        _CODE_DIGEST.append(h.hexdigest())
    return _CODE_DIGEST[0]


def job_key(scenario, seed: int, flow_time: float | None,
            effect_modules: tuple[str, ...] = (), settle_from=None,
            kind: str | None = None) -> str:
    """The hash of everything that determines a run's result; `effect_modules` are the user
    effect files of the run settings (their content counts, not their path); `settle_from`,
    the scenario whose settled state a run is released from (engine/settled.py); `kind`, the
    floating-point paths of the machine that runs it (float_kind.py; None: this one's)."""
    import numpy
    import pymunk

    from ..effects.base import inline_digest
    from .float_kind import float_kind

    def plain(sc) -> dict:
        content = dataclasses.asdict(sc)
        content.pop("source", None)             # where the file lives does not matter
        return content

    released = {} if settle_from is None else dict(released_from=plain(settle_from))
    blob = json.dumps(dict(orepass=__version__, code=code_digest(), scenario=plain(scenario),
                           **released,
                           engine=(pymunk.version, pymunk.chipmunk_version, numpy.__version__),
                           float_kind=kind or float_kind(),
                           seed=int(seed),
                           flow_time=flow_time,
                           user_effects=sorted(_file_digest(p) for p in effect_modules),
                           inline_effects=inline_digest(e.name for e in scenario.effects)),
                      sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()


def _json_default(x):
    if hasattr(x, "tolist"):                    # numpy scalars and arrays
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not cache data")


def _allowed(annotation: str) -> tuple[type, ...]:
    """The JSON types a RunResult field may hold, from its annotation ("float | None")."""
    kinds = {"str": (str,), "int": (int,), "bool": (bool,), "float": (int, float),
             "dict": (dict,), "list": (list,), "None": (type(None),)}
    out: tuple[type, ...] = ()
    for part in annotation.split("|"):
        out += kinds.get(part.strip().split("[")[0], ())
    return out


def encode(key: str, result) -> bytes:
    """A RunResult as UTF-8 JSON: its fields, and the key it is stored under."""
    return json.dumps(dict(key=key, result=dataclasses.asdict(result)), sort_keys=True,
                      separators=(",", ":"), default=_json_default).encode("utf-8")


def decode(key: str, payload: bytes):
    """The RunResult of a payload, or None if it is not exactly one, stored under `key`:
    every field present, no other, each of its declared type (a bool is no int)."""
    from ..engine.simulation import RunResult

    try:
        data = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict) or set(data) != {"key", "result"} or data["key"] != key:
        return None
    fields, values = dataclasses.fields(RunResult), data["result"]
    if not isinstance(values, dict) or set(values) != {f.name for f in fields}:
        return None
    for f in fields:
        v, allowed = values[f.name], _allowed(str(f.type))
        if not isinstance(v, allowed) or (isinstance(v, bool) and bool not in allowed):
            return None
    result = RunResult(**values)
    return result if result.complete is True else None


class RunCache:
    """get / put RunResults by key; counts hits, misses and rejected (corrupt or forged)
    entries. The first time the cache cannot be used it warns once and stores nothing more
    (entries it can still read are still used)."""

    def __init__(self, directory: str | Path | None = None, *, key_file: Path | None = None):
        self.dir = Path(directory) if directory is not None else default_dir()
        self.hits = self.misses = self.rejected = 0
        self.disabled: str | None = None        # why the cache is off (warned once)
        self._key_file = key_file
        self._secret: bytes | None = None

    def _path(self, key: str) -> Path:
        return self.dir / key[:2] / f"{key}.run"

    def _disable(self, why: str) -> None:
        if self.disabled is None:
            self.disabled = why
            print(f"warning: run cache {self.dir}: {why}; going on without caching",
                  file=sys.stderr, flush=True)

    def _key(self) -> bytes | None:
        if self._secret is None and self.disabled is None:
            try:
                self._secret = load_key(self._key_file)
            except CacheKeyError as exc:
                self._disable(str(exc))
        return self._secret

    def _sign(self, secret: bytes, key: str, payload: bytes) -> bytes:
        return hmac.new(secret, MAGIC + key.encode() + b"\n" + payload,
                        hashlib.sha256).hexdigest().encode()

    def get(self, key: str):
        secret = self._key()
        path = self._path(key)
        try:
            data = path.read_bytes() if secret is not None else None
        except OSError:                         # absent, or a folder that cannot be read
            data = None
        if data is None:
            self.misses += 1
            return None
        head, rest = data[:len(MAGIC)], data[len(MAGIC):]
        digest, _, payload = rest.partition(b"\n")
        result = None
        if head == MAGIC and hmac.compare_digest(digest, self._sign(secret, key, payload)):
            result = decode(key, payload)
        if result is None:
            self.rejected += 1                  # truncated, altered, forged: recompute
            self.misses += 1
            try:
                path.unlink(missing_ok=True)
            except OSError:
                pass
            return None
        self.hits += 1
        return result

    def put(self, key: str, result) -> None:
        if not result.complete:                 # an interrupted run is not a result
            return
        secret = self._key()
        if secret is None or self.disabled is not None:
            return
        payload = encode(key, result)
        path = self._path(key)
        try:
            self.dir.mkdir(mode=0o700, parents=True, exist_ok=True)
            path.parent.mkdir(mode=0o700, exist_ok=True)
            # one temporary name per process: two processes may store the same run at once
            write_bytes_atomic(path, MAGIC + self._sign(secret, key, payload) + b"\n" + payload,
                               suffix=f".{os.getpid()}.tmp")
        except OSError as exc:                  # read-only, not a folder, disk full, EFBIG
            self._disable(f"cannot write ({exc.strerror or exc})")

    def entries(self) -> list[Path]:
        return sorted(self.dir.glob("??/*.run")) if self.dir.is_dir() else []

    def info(self) -> dict:
        files = self.entries()
        return dict(directory=str(self.dir), entries=len(files),
                    bytes=sum(f.stat().st_size for f in files))

    def clear(self) -> int:
        """Delete every entry; a folder that refuses is an InputError naming it."""
        files = self.entries()
        try:
            for f in files:
                f.unlink(missing_ok=True)
            for tmp in self.dir.glob("??/*.tmp") if self.dir.is_dir() else []:
                tmp.unlink(missing_ok=True)
        except OSError as exc:
            from ..errors import InputError

            raise InputError("", "cache", f"{self.dir}: cannot delete its runs "
                                          f"({exc.strerror or exc})") from None
        return len(files)
