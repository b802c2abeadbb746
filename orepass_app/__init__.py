"""orepass: discrete-element simulation of granular flow in ore passes and silos.

The Python API (orepass_app.api) is importable from here: `orepass_app.run`,
`orepass_app.Study.load(...).compare(...)`, ... It loads on first use, so the command line
and `orepass --version` do not pay for it.
"""

__version__ = "0.2.0"

_API = ("Calibration", "Comparison", "Diagnosis", "RunResult", "RunSettings", "Scenario",
        "Study", "Sweep", "calibrate", "compare", "diagnose", "load_measurements",
        "load_scenario", "load_study", "run", "run_settings", "show", "sweep", "synth")
_EFFECTS = ("Effect", "EffectSpec", "Param", "register")

__all__ = ["__version__", *_API, *_EFFECTS]


def __getattr__(name: str):
    if name in _API:
        from . import api

        return getattr(api, name)
    if name in _EFFECTS:
        from . import effects

        return getattr(effects, name)
    raise AttributeError(f"module 'orepass_app' has no attribute {name!r}")
