"""Which floating-point paths a machine's runs take: part of a run's identity.

numpy picks its float64 loops when it is imported, by the CPU's vector units (with AVX-512
it uses other code for power, the trigonometric functions...; the disks' mass `radius ** 3`
is one of them). Their last bits differ, and a DEM run is chaotic, so the same scenario and
seed give other numbers of the same statistics on an Intel Xeon with AVX-512 and on an AMD
EPYC without it. A result is reproducible only among machines of one kind: the run cache keys
on the kind (a cache shared between kinds, on a network home, never mixes them), and a Dask
cluster whose workers are of several kinds is warned about, since which worker took a run
would then decide its numbers.
"""

from __future__ import annotations

import platform
import warnings


def float_kind() -> str:
    """This process's kind: the architecture and the SIMD targets numpy dispatches to here
    (e.g. "x86_64 X86_V3" for AVX2, "x86_64 X86_V3+X86_V4+AVX512_ICL" with AVX-512), as
    numpy sees them (NPY_DISABLE_CPU_FEATURES counts)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    used = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    return f"{platform.machine()} {'+'.join(used) or 'baseline'}"


def cluster_float_kind(client) -> str:
    """The kind of a Dask cluster's workers (asked of each). Several kinds: a warning, and a
    kind of its own ("mixed: a | b"), so its runs are cached apart from either kind's."""
    client.wait_for_workers(1)            # none yet: the runs would wait for one anyway
    kinds = sorted(set(client.run(float_kind).values()))
    if len(kinds) == 1:
        return kinds[0]
    warnings.warn(f"the Dask cluster's workers are of {len(kinds)} CPU kinds "
                  f"({'; '.join(kinds)}): a run's last digits, and so its numbers, depend on "
                  f"which kind ran it; use workers of one kind for reproducible results",
                  stacklevel=3)
    return "mixed: " + " | ".join(kinds)
