#!/usr/bin/env python3
"""Table 5.2 / 5.3 shaped summaries of out/learned_vs_cfar (synthetic data).

Reads the depth-eval JSON files of graphs/learned_vs_cfar.toml (eval.json:
learned depth + learned mask, eval_std.json: same depth + std mask,
eval_cfar.json: CA-CFAR) and prints Markdown tables.
"""
import json
import sys
from pathlib import Path


def rows(path):
    return {r["sequence"]: r for r in json.loads(Path(path).read_text())["rows"]}


def main(folder):
    d = Path(folder)
    net, std, cfar = rows(d / "eval.json"), rows(d / "eval_std.json"), rows(d / "eval_cfar.json")
    seqs = list(net)
    keys = ["abs_rel", "sq_rel", "rmse", "delta1"]
    print("| sequence | AbsRel learned / CFAR | SqRel learned / CFAR | RMSE learned / CFAR | δ<1.25 learned / CFAR | coverage learned / CFAR |")
    print("|---|---|---|---|---|---|")
    mean = {k: [0.0, 0.0] for k in keys + ["coverage"]}
    for s in seqs:
        cells = []
        for k in keys:
            a, b = net[s]["errors"][k], cfar[s]["errors"][k]
            mean[k][0] += a / len(seqs)
            mean[k][1] += b / len(seqs)
            cells.append(f"{a:.3f} / {b:.3f}")
        a, b = net[s]["coverage"], cfar[s]["coverage"]
        mean["coverage"][0] += a / len(seqs)
        mean["coverage"][1] += b / len(seqs)
        cells.append(f"{a:.3f} / {b:.3f}")
        print(f"| {s} | " + " | ".join(cells) + " |")
    print("| **mean** | " + " | ".join(f"**{mean[k][0]:.3f}** / {mean[k][1]:.3f}" for k in keys + ["coverage"]) + " |")
    print()
    print("| sequence | F-score learned head | F-score std of P | F-score CFAR mask |")
    print("|---|---|---|---|")
    m = [0.0, 0.0, 0.0]
    for s in seqs:
        f = [net[s]["f_score"], std[s]["f_score"], cfar[s]["f_score"]]
        m = [x + y / len(seqs) for x, y in zip(m, f)]
        print(f"| {s} | {f[0]:.4f} | {f[1]:.4f} | {f[2]:.4f} |")
    print(f"| **mean** | **{m[0]:.4f}** | {m[1]:.4f} | {m[2]:.4f} |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/learned_vs_cfar")
