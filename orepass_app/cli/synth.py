"""`orepass synth STUDY --hide EFFECT:param=value --out DIR`: measurements from a truth model."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .. import api
from ..errors import InputError
from ..recording.atomic import prepare_out_dir
from .base import app, exit_codes
from .options import Seeds, StudyArg, out_option, out_path, with_run_settings
from .progress import ConsoleWatcher
from .verbosity import say

SYNTH_CSV = "measurements.csv"


@app.command("synth")
@with_run_settings
def synth_cmd(
    study: StudyArg,
    hide: Optional[list[str]] = typer.Option(None, "--hide", help="EFFECT:param=value,... "
                                             "the truth model has and the study lacks (repeat "
                                             "for several; none: the study's own model)."),
    noise: float = typer.Option(0.0, "--noise", min=0.0, max=1.0, help="Relative measurement "
                                "noise (a fraction, 0-1: 0.05 = 5% of each value, one sigma)."),
    seeds: Seeds = None,
    out_dir: Optional[Path] = out_option(
        None,
        f"Output directory (a path; created if missing): {SYNTH_CSV} and "
        f"{SYNTH_CSV}.truth.json (the truth model). A path ending in .csv that is not a "
        f"folder is still taken as --csv, with a warning."),
    csv: Optional[Path] = typer.Option(
        None, "--csv", parser=out_path,
        help="The measurement CSV to write instead (a path in an existing directory); the "
             "truth goes beside it as FILE.truth.json."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the noise generator, an integer "
                             ">= 0 (no unit)."),
    *, settings,
):
    """Measurements from a truth model with a hidden effect, in the measurement-file format."""
    from ..effects import EffectSpec

    with exit_codes():
        out_file = synth_target(out_dir, csv)
    with exit_codes(f"interrupted: {out_file} not written"):
        hidden = tuple(EffectSpec.parse(h, "--hide") for h in hide or [])
        truth = api.synth(study, out_file, hide=hidden, settings=settings, noise=noise,
                          seeds=seeds, noise_seed=seed, watch=ConsoleWatcher())
    say(f"wrote {truth['values']} values to {out_file} (truth: {truth['truth_path']})")


def synth_target(out_dir: Path | None, csv: Path | None) -> Path:
    """The CSV to write: --csv FILE, or DIR/measurements.csv for --out DIR (made here)."""
    import warnings

    if (out_dir is None) == (csv is None):
        raise InputError("", "--out", "give --out DIR (writes DIR/measurements.csv) or --csv "
                                      "FILE, one of them")
    if csv is not None:
        return csv
    if out_dir.suffix.lower() == ".csv" and not out_dir.is_dir():
        warnings.warn(f"--out {out_dir}: --out names a folder in every command; taken as "
                      f"--csv {out_dir} (use --csv for a file)", FutureWarning, stacklevel=2)
        return out_dir
    prepare_out_dir(out_dir)
    return out_dir / SYNTH_CSV
