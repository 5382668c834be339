"""fit --prior: worst plane normal error on analytic rooms (2 % depth, 5° normal noise,
12 boundary gaps), each prior, 8 seeds at 256x512. Prints a table.

    python benchmarks/bench_priors.py
"""

from __future__ import annotations

import numpy as np

from popup_cli.analytic import add_noise, analytic_room
from popup_cli.fit import PRIORS, fit_bundle
from popup_cli.segment import segment_bundle


def worst_errors(prior, seeds=range(8)):
    worst, median = [], []
    for seed in seeds:
        truth = analytic_room(256, seed=seed)
        b = add_noise(analytic_room(256, seed=seed), seed=seed, gaps=12)
        for key in ("labels", "planes"):
            b.arrays.pop(key, None)
        segment_bundle(b)
        fit_bundle(b, prior=prior, rng=0)
        errs = []
        tl, fl = truth["labels"], b["labels"]
        for k in range(1, len(b["planes"]) + 1):
            m = fl == k
            if m.sum() < 0.002 * m.size:
                continue
            t = np.bincount(tl[m]).argmax()
            if t == 0:
                continue
            n_true, n_fit = truth["planes"][t - 1, :3], b["planes"][k - 1, :3]
            errs.append(np.degrees(np.arccos(np.clip(n_true @ n_fit, -1, 1))))
        worst.append(max(errs))
        median.append(np.median(errs))
    return np.median(median), np.median(worst), max(worst)


def main():
    print("| prior | median plane error (°) | median worst (°) | worst (°) |")
    print("|---|---|---|---|")
    for prior in PRIORS:
        med, mworst, worst = worst_errors(prior)
        print(f"| {prior} | {med:.3f} | {mworst:.3f} | {worst:.3f} |")


if __name__ == "__main__":
    main()
