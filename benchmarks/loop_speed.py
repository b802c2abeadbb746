"""How long the loop takes: diagnose and calibrate wall times, against the code before a change,
on the same machine in one run, cold caches, with the verdicts of each.

Each workload is run by the command line (a subprocess, so nothing is shared but the disk) once
with `--after REF` (default HEAD) and once with `--before REF`, each checked out in a temporary
git worktree, each
with a fresh run cache; the two alternate, so a change in the machine's load touches both. The
measurements come from `orepass synth` (this checkout) and are the same file for both. The
ratio that the issue's target is stated in is the diagnosis against one `compare` of the same
study and seeds, timed the same way.

    python benchmarks/loop_speed.py                                  # the default workloads
    python benchmarks/loop_speed.py --workloads diagnose_quick --before d6b19e0
    python benchmarks/loop_speed.py --report                         # print the table only
    python benchmarks/loop_speed.py --before 85f1379 --candidates default --after-args=--reuse-settle
    python benchmarks/loop_speed.py --workloads diagnose_lopes2019 --seeds 4 --candidates default --codes after

`--codes after` measures one side only (a workload too long to run twice in a session); the
table then shows "-" for the other, and no ratio.

Results go to benchmarks/results/loop_speed.json, one entry per (workload, code) as each one
finishes: an interrupted benchmark started again skips what it has.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import RESULTS, machine_info, write_json  # noqa: E402

OUT = RESULTS / "loop_speed.json"
QUICK_HIDDEN = "plate_friction:mu_p=0.01"

# name -> (the study, the measurements' hidden effect, the command after `orepass`)
WORKLOADS = {
    "compare_quick": ("quick", QUICK_HIDDEN, ["compare", "quick", "--seeds", "{seeds}"]),
    "diagnose_quick": ("quick", QUICK_HIDDEN,
                       ["diagnose", "quick", "--seeds", "{seeds}", "--candidates",
                        "{candidates}", "--out", "{out}"]),
    "calibrate_quick": ("quick", QUICK_HIDDEN,
                        ["calibrate", "quick", "--seeds", "{seeds}", "--effect",
                         "plate_friction", "--max-evals", "12", "--out", "{out}"]),
    "diagnose_lopes2019": ("lopes2019", None,
                           ["diagnose", "lopes2019", "--seeds", "{seeds}", "--candidates",
                            "{candidates}", "--out", "{out}"]),
}


def _cli(tree: Path, args: list[str], cache: Path, log: Path) -> tuple[float, int]:
    env = dict(os.environ, PYTHONPATH=str(tree), OREPASS_CACHE_DIR=str(cache))
    t0 = time.perf_counter()
    with log.open("w") as f:
        code = subprocess.run([sys.executable, "-m", "orepass_app.cli", *args], env=env,
                              stdout=f, stderr=subprocess.STDOUT, cwd=tree).returncode
    return time.perf_counter() - t0, code


def _outcome(out: Path) -> dict:
    """The verdict (diagnose) or the fit (calibrate) the command wrote."""
    if (out / "diagnose.json").exists():
        d = json.loads((out / "diagnose.json").read_text())
        v = d["verdict"]
        return dict(verdict=v["status"], effect=v.get("effect"), params=v.get("params"),
                    runs=d.get("runs"))
    if (out / "calibrate.json").exists():
        d = json.loads((out / "calibrate.json").read_text())
        return dict(best=d["best"]["values"], score=d["best"]["score"], runs=d.get("runs"))
    return {}


def _worktree(ref: str, where: Path) -> Path:
    subprocess.run(["git", "worktree", "add", "--detach", "-f", str(where), ref], cwd=ROOT,
                   check=True, capture_output=True)
    return where


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", default="d6b19e0",
                    help="the code to compare with (a git ref; default: main before issue 16's "
                         "batching)")
    ap.add_argument("--after", default="HEAD",
                    help="the code measured (a git ref, checked out apart like --before, so "
                         "edits in the working tree do not reach a running benchmark)")
    ap.add_argument("--workloads", default="compare_quick,diagnose_quick",
                    help=f"comma-separated, from {', '.join(WORKLOADS)}")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--candidates", default="plate_friction,air_drag",
                    help="comma-separated, or 'default': diagnose's own default candidates")
    ap.add_argument("--after-args", default="",
                    help="options added to the measured code's diagnose and calibrate (e.g. "
                         "'--reuse-settle', which the code before may not have)")
    ap.add_argument("--codes", default="before,after",
                    help="which sides to run: before,after (default), or one of them")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args()
    data = json.loads(a.out.read_text()) if a.out.exists() else dict(entries=[])
    if not a.report:
        run(a, data)
    report(data)


def run(a, data: dict) -> None:
    names = [w for w in a.workloads.split(",") if w]
    unknown = [w for w in names if w not in WORKLOADS]
    if unknown:
        sys.exit(f"--workloads: unknown {', '.join(unknown)}; allowed: {', '.join(WORKLOADS)}")
    codes = [c for c in a.codes.split(",") if c]
    if not codes or set(codes) - {"before", "after"}:
        sys.exit(f"--codes: {a.codes!r}; allowed: before, after, or before,after")
    after = subprocess.run(["git", "rev-parse", "--short", a.after], cwd=ROOT, check=True,
                           capture_output=True, text=True).stdout.strip()
    config = dict(seeds=a.seeds, candidates=a.candidates, before=a.before, after=after)
    if a.after_args:
        config["after_args"] = a.after_args
    done = {(e["workload"], e["code"]) for e in data["entries"] if e["config"] == config}
    with tempfile.TemporaryDirectory(prefix="loop-speed-") as tmp:
        tmp = Path(tmp)
        trees = {code: _worktree(after if code == "after" else a.before, tmp / code)
                 for code in ("after", "before") if code in codes}
        try:
            for name in names:
                study, hidden, template = WORKLOADS[name]
                meas = (_measurements(trees["after" if "after" in trees else "before"], study,
                                      hidden, tmp) if hidden else None)
                for code in ("before", "after"):
                    if code not in codes:
                        continue
                    if (name, code) in done:
                        continue
                    out = tmp / f"{name}-{code}"
                    args = [x.format(seeds=a.seeds, candidates=a.candidates, out=out)
                            for x in _template(template, a.candidates)]
                    if code == "after" and template[0] != "compare":
                        args += a.after_args.split()
                    if meas is not None:
                        args += ["--measurements", str(meas)]
                    print(f"{name} ({code}): orepass {' '.join(args)}", flush=True)
                    wall, rc = _cli(trees[code], args, tmp / f"cache-{name}-{code}",
                                    tmp / f"{name}-{code}.log")
                    entry = dict(workload=name, code=code, config=config, wall_s=wall,
                                 exit=rc, **_outcome(out), machine=machine_info())
                    print(f"  {wall:.0f} s, exit {rc}: {_outcome(out)}", flush=True)
                    data["entries"].append(entry)
                    write_json(a.out, data)
        finally:
            for tree in trees.values():
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT,
                               capture_output=True)


def _template(template: list[str], candidates: str) -> list[str]:
    """The command; `--candidates` left out for 'default' (the command's own choice)."""
    if candidates != "default" or "--candidates" not in template:
        return template
    i = template.index("--candidates")
    return template[:i] + template[i + 2:]


def _measurements(tree: Path, study: str, hidden: str, tmp: Path) -> Path:
    """The measured code's synth of the study with `hidden`, 2% noise, 4 truth seeds (made
    once per benchmark run, for every workload of the study)."""
    path = tmp / f"{study}-m.csv"
    if not path.exists():
        subprocess.run([sys.executable, "-m", "orepass_app.cli", "synth", study, "--hide",
                        hidden, "--noise", "0.02", "--seeds", "4", "--csv", str(path)],
                       env=dict(os.environ, PYTHONPATH=str(tree),
                                OREPASS_CACHE_DIR=str(tmp / "cache-synth")),
                       check=True, capture_output=True, cwd=tree)
    return path


def _outcome_text(e: dict | None) -> str:
    if e is None:
        return "-"
    if "verdict" in e:
        return f"{e['verdict']} {e.get('effect') or ''} {e.get('params') or ''}".strip()
    if "best" in e:
        return f"{e['best']} score {e['score']:.3g}"
    return f"exit {e['exit']}"


def report(data: dict) -> None:
    rows: dict[tuple, dict] = {}
    for e in data["entries"]:                   # the latest entry of each wins
        rows[(e["workload"], json.dumps(e["config"], sort_keys=True), e["code"])] = e
    print("| workload | seeds, candidates | before (s) | after (s) | after / before | "
          "outcome before | outcome after |")
    print("|---|---|---|---|---|---|---|")
    for w, cfg in dict.fromkeys((w, cfg) for w, cfg, _ in rows):
        b, a = rows.get((w, cfg, "before")), rows.get((w, cfg, "after"))
        c = json.loads(cfg)
        wall = [f"{e['wall_s']:.0f}" if e else "-" for e in (b, a)]
        ratio = f"{a['wall_s'] / b['wall_s']:.2f}" if a and b else "-"
        extra = f" (after: {c['after_args']})" if c.get("after_args") else ""
        print(f"| {w} | {c['seeds']}, {c['candidates']}{extra} | {wall[0]} | {wall[1]} | {ratio} | "
              f"{_outcome_text(b)} | {_outcome_text(a)} |")
    for (w, cfg, code), d in rows.items():
        base = rows.get(("compare_quick", cfg, code))
        if w == "diagnose_quick" and base:
            print(f"diagnose quick / compare quick ({code}): {d['wall_s'] / base['wall_s']:.1f}x")


if __name__ == "__main__":
    main()
