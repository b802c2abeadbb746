"""A one-case study and its measurements, written for the CLI tests that need both (signals,
write faults, Dask): `orepass synth` in a subprocess with its own cache folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

CLI = [sys.executable, "-m", "orepass_app.cli"]


def study_with_measurements(tmp_path: Path, *, name: str, seeds: int,
                            scenario: str = "test/tiny", noise: float = 0.05
                            ) -> tuple[Path, Path]:
    """study.toml (one case of `scenario`, `seeds` per case) and m.csv synthesised from one
    seed with synth's relative `noise` (and sigma); returns their paths. 5% by default: one
    truth seed and the model's own seeds then agree by a wide margin. With none the sigma is
    a 5 mm/s floor, and whether chaotic runs agree that closely depends on the CPU's
    floating-point paths (it held on an Intel Xeon with AVX-512, not on an AMD EPYC)."""
    study = tmp_path / "study.toml"
    study.write_text(f'[study]\nname = "{name}"\nseeds = {seeds}\n[[cases]]\n'
                     f'name = "{Path(scenario).name}"\nscenario = "{scenario}"\n')
    meas = tmp_path / "m.csv"
    synth = subprocess.run([*CLI, "synth", study, "--seeds", "1", "--workers", "1", "--csv",
                            meas, "--noise", str(noise)], capture_output=True, text=True, timeout=300,
                           env=dict(os.environ, OREPASS_CACHE_DIR=str(tmp_path / "c0")))
    assert synth.returncode == 0, synth.stderr
    return study, meas
