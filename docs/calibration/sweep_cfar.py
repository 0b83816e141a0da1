#!/usr/bin/env python3
"""Runs graphs/cfar_depth.toml over generated sequences (synthetic) with the
simulator's physical knobs set from the command line and prints the CFAR
scores per sequence and their mean, next to the thesis' range on real
ColoRadar data (REFERENCE.md section 1).

    cargo build --release
    python3 docs/calibration/sweep_cfar.py --frames 20 --seeds 1 2 3 \
        --set radar.noise_sigma=8 --set radar.multipath_gain=0.5

Each `--set` is passed to `radarflow run` unchanged, so any node's param can
be varied (the CFAR's too). Results are synthetic: they say how hard the
simulator is, not how good CFAR is on real data.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
METRICS = ["abs_rel", "sq_rel", "rmse", "rmse_log", "delta1"]
THESIS = {"abs_rel": (0.30, 0.45), "rmse": (1.5, 1.9), "delta1": (0.48, 0.65)}


def run(scene, seed, frames, sets, binary):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "eval.json")
        cmd = [binary, "run", os.path.join(ROOT, "graphs/cfar_depth.toml"), "--no-progress", "--log", "error"]
        for s in [f"radar.scene={scene}", f"radar.seed={seed}", f"radar.frames={frames}",
                  f"eval.output={out}", f"eval.table={os.path.join(tmp, 'eval.md')}",
                  f"render.every=1000000", f"render.out_dir={tmp}"] + sets:
            cmd += ["--set", s]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed:\n{res.stderr}")
        with open(out) as f:
            return json.load(f)["rows"][0]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["hallway", "lab"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--binary", default=os.path.join(ROOT, "target/release/radarflow"))
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    a = ap.parse_args()
    rows = []
    for scene in a.scenes:
        for seed in a.seeds:
            r = run(scene, seed, a.frames, a.sets, a.binary)
            rows.append((scene, seed, r))
    head = ["sequence"] + METRICS + ["coverage", "F-score"]
    if a.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
    else:
        print("  ".join(f"{h:>10}" for h in head))
    def line(name, vals):
        if a.markdown:
            print("| " + " | ".join([name] + [f"{v:.3f}" for v in vals]) + " |")
        else:
            print(f"{name:>10}  " + "  ".join(f"{v:10.3f}" for v in vals))
    allv = []
    for scene, seed, r in rows:
        vals = [r["errors"][m] for m in METRICS] + [r["coverage"], r["f_score"]]
        allv.append(vals)
        line(f"{scene} {seed}", vals)
    mean = [sum(c) / len(c) for c in zip(*allv)]
    line("mean", mean)
    inside = all(lo <= mean[METRICS.index(m)] <= hi for m, (lo, hi) in THESIS.items())
    print(f"thesis CFAR on ColoRadar: AbsRel 0.30-0.45, RMSE 1.5-1.9, d<1.25 0.48-0.65; "
          f"mean {'inside' if inside else 'OUTSIDE'} all three ranges", file=sys.stderr)


if __name__ == "__main__":
    main()
