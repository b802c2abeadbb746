"""Shared fixtures for the CLI tests: run the real command line, write scenario variants."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
TINY = REPO / "scenarios" / "test" / "tiny.toml"

# The run cache (orepass_app/cache.py): one fresh directory per test session, never the user's
# ~/.cache/orepass, so no test reuses a run from another session. Set before any test (and
# any subprocess it starts) reads it. OREPASS_TEST_CACHE_DIR names one to share on purpose:
# the slow set (tests/test_diagnose_builtin.py) repeats computations of
# benchmarks/diagnose_confusion.py exactly, and with that benchmark's cache it reuses its runs
# (a cache entry is keyed on orepass's source digest, so only runs of this very code).
# Only for the slow set: tests/test_cache.py counts simulations and needs a fresh cache.
os.environ["OREPASS_CACHE_DIR"] = (os.environ.get("OREPASS_TEST_CACHE_DIR")
                                   or tempfile.mkdtemp(prefix="orepass-test-cache-"))
# The cache's signing key (runs/cache_key.py) likewise: a fresh one in a temporary folder, never
# the user's ~/.config/orepass/cache.key, unless OREPASS_TEST_CACHE_DIR shares a cache on
# purpose: its entries are signed with the user's key (or OREPASS_TEST_CACHE_KEY_FILE's).
if os.environ.get("OREPASS_TEST_CACHE_KEY_FILE"):
    os.environ["OREPASS_CACHE_KEY_FILE"] = os.environ["OREPASS_TEST_CACHE_KEY_FILE"]
elif not os.environ.get("OREPASS_TEST_CACHE_DIR"):
    os.environ["OREPASS_CACHE_KEY_FILE"] = os.path.join(
        tempfile.mkdtemp(prefix="orepass-test-key-"), "cache.key")


@pytest.fixture
def orepass():
    """Run `python -m orepass_app.cli ARGS` in a subprocess: real exit codes, real stderr."""

    def run(*args, cwd=None, timeout=120):
        return subprocess.run([sys.executable, "-m", "orepass_app.cli", *map(str, args)],
                              capture_output=True, text=True, cwd=cwd, timeout=timeout)

    return run


@pytest.fixture
def tiny_with(tmp_path):
    """A copy of scenarios/test/tiny.toml with one edit: `tiny_with("count = 450", "count = -3")`
    replaces text (the old text must occur); `tiny_with(append="...")` adds lines at the end."""

    def make(old: str | None = None, new: str = "", *, append: str = "",
             name: str = "bad.toml") -> Path:
        text = TINY.read_text(encoding="utf-8")
        if old is not None:
            assert old in text, f"{old!r} not in {TINY}"
            text = text.replace(old, new, 1)
        path = tmp_path / name
        path.write_text(text + append, encoding="utf-8")
        return path

    return make


# The files that take longest (`--durations`: minutes each on 2 cores) go to the workers first,
# so the default set does not end with one worker on a five-minute file while the other idles
# (pytest-xdist --dist loadfile hands out whole files in collection order).
LONG_FILES = ("test_diagnose.py", "test_resume.py", "test_compare.py")


def pytest_collection_modifyitems(config, items):
    def rank(item) -> int:
        name = Path(str(item.fspath)).name
        return LONG_FILES.index(name) if name in LONG_FILES else len(LONG_FILES)

    items.sort(key=rank)            # stable: the order within a file, and of the rest, stays
