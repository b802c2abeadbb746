"""The same scenario and seed give the same numbers as before the package was regrouped.

`tests/data/regression/results_before_move.json` was written by `orepass run` at 77d869c (the
flat layout, pymunk 7.4.0); a change that moves code must not move these numbers. A change that
means to (new physics in a default, another pymunk) records them again and says why.

The numbers are those of one kind of CPU: numpy picks its float64 loops (power, the
trigonometric functions) by the CPU's vector units, their last bits differ, and chaotic runs
carry that far. The same code that gave results_before_move.json on an Intel Xeon with
AVX-512 gives results_before_move_avx2.json on an AMD EPYC without it (recorded at 91fea5f);
the test takes the file for the CPU it runs on.

tiny_effects.toml@1 was recorded again in both files when plate friction became a force
predicted between steps (it had been a pivot joint per grain inside pymunk's solver); the
AVX2 numbers came from an AVX-512 machine with numpy's AVX-512 loops switched off
(NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"), which gives that file's other runs to the
bit. Each file's "rerecorded" entry says so.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from numpy._core._multiarray_umath import __cpu_features__

from orepass_app.engine.scenario import load_scenario
from orepass_app.engine.simulation import run
from orepass_app.shipped import resolve_scenario

DATA = Path(__file__).resolve().parent / "data" / "regression"
AVX512 = __cpu_features__.get("AVX512_SKX", False)
REFERENCE = json.loads((DATA / ("results_before_move.json" if AVX512 else
                                "results_before_move_avx2.json")).read_text())["runs"]
REPO = Path(__file__).resolve().parent.parent


def _same(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, float) and b is not None:
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15), f"{where}: {a} != {b}"
    else:
        assert a == b, f"{where}: {a} != {b}"


@pytest.mark.parametrize("key", sorted(REFERENCE))
def test_same_numbers_as_before_the_move(key):
    name, seed = key.rsplit("@", 1)
    path = REPO / name if name.endswith(".toml") else resolve_scenario(name)
    r = run(load_scenario(path), int(seed)).to_json_dict()
    ref = REFERENCE[key]
    got = {k: r[k] for k in ref if k != "arch_particles"}
    got["arch_particles"] = r["arch"]["particles"] if r["arch"] else None
    _same(ref, got, key)
