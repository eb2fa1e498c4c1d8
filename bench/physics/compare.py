"""Compare the averages of the reference's and this checkout's runs (see run.sh).

usage: compare.py WORK RESULTS_CSV HEAD_REV REF_REV "SEEDS" "THREADS" N:NU...

Each code's estimate of a quantity is the mean over its seeds' runs. Its standard
error is the larger of two: from the runs' own block-averaged errors,
sqrt(sum se_i^2) / K, and from the scatter of the K runs' means, sd / sqrt(K). The
second catches error bars that blocking underestimates (a correlation time longer
than the blocks a run is long enough to have).
"""

import csv
import json
import math
import statistics
import sys

# summary.json quantity, label
QUANTITIES = [
    ("p_xx_reduced", "p_xx*"),
    ("p_yy_reduced", "p_yy*"),
    ("p_zz_reduced", "p_zz*"),
    ("p_xy_reduced", "p_xy*"),
    ("pressure_reduced", "p*"),
    ("temperature_reduced", "T*"),
    ("collision_rate", "collision rate"),
    ("dissipation_rate", "dissipation rate / V"),
    ("contacts_per_particle", "contacts per particle"),
]
FLAG, FAIL = 3.0, 4.0


def summary(work, label):
    with open(f"{work}/{label}/summary.json") as f:
        return json.load(f)


def series(work, label):
    """A run's time series as text, without its wall-clock column."""
    with open(f"{work}/{label}/timeseries.csv", newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if name != "wall_seconds"]
    return [[row[i] for i in keep] for row in rows]


def pooled(runs, key):
    """Mean over the runs, its standard error, the ratio of the scatter's error
    to the blocking one (None for a single run or no blocked error), and how
    many runs' errors had no plateau."""
    est = [r["quantities"][key] for r in runs]
    means = [e["mean"] for e in est]
    # serde writes a NaN or infinite error as null.
    errors = [math.inf if e["stderr"] is None else e["stderr"] for e in est]
    no_plateau = sum(not e.get("plateau", True) for e in est)
    k = len(means)
    blocked = math.sqrt(sum(s * s for s in errors)) / k
    if k < 2:
        return means[0], blocked, None, no_plateau
    scatter = statistics.stdev(means) / math.sqrt(k)
    ratio = scatter / blocked if 0 < blocked < math.inf else None
    return statistics.fmean(means), max(blocked, scatter), ratio, no_plateau


def main():
    work, out, head_rev, ref_rev, seeds, threads = sys.argv[1:7]
    seeds, threads = seeds.split(), threads.split()
    cases = [c.split(":") for c in sys.argv[7:]]
    rows, failed = [], False
    for n, nu in cases:
        ref = [summary(work, f"ref-{n}-{nu}-s{s}") for s in seeds]
        head = [summary(work, f"head-{n}-{nu}-s{s}-t{threads[0]}") for s in seeds]
        strain = head[0]["config"]["run"]["production_strain"]
        wall = [sum(r["wall_seconds"] for r in runs) for runs in (ref, head)]
        print(f"\nN = {n}, nu = {nu}: {len(seeds)} seeds, production strain {strain:g} each"
              f" (reference {wall[0]:.0f} s in all, this checkout on {threads[0]}"
              f" thread(s) {wall[1]:.0f} s)")
        print(f"{'quantity':<24}{'reference ' + ref_rev:>24}{'this checkout ' + head_rev:>24}"
              f"{'z':>7}{'scatter/blocking':>18}{'no plateau':>12}")
        for key, label in QUANTITIES:
            (rm, rs, rr, rp), (hm, hs, hr, hp) = pooled(ref, key), pooled(head, key)
            se = math.hypot(rs, hs)
            z = (hm - rm) / se if se > 0 else 0.0
            mark = "  <-" if abs(z) > FLAG else ""
            failed |= abs(z) > FAIL
            ratios = " ".join("-" if r is None else f"{r:.1f}" for r in (rr, hr))
            print(f"{label:<24}{rm:>14.5g} ± {rs:<7.2g}{hm:>14.5g} ± {hs:<7.2g}"
                  f"{z:>7.2f}{ratios:>18}{f'{rp} {hp}':>12}{mark}")
            rows.append([n, nu, key, len(seeds), rm, rs, hm, hs, z, rr, hr, rp, hp])
        one = f"head-{n}-{nu}-s{seeds[0]}-t{threads[0]}"
        for t in threads[1:]:
            same = series(work, one) == series(work, f"head-{n}-{nu}-s{seeds[0]}-t{t}")
            failed |= not same
            rows.append([n, nu, f"same_bits_on_{t}_threads", 1, "", "", "", "", "",
                         "", "", "", int(same)])
            print(f"seed {seeds[0]}'s time series on {t} threads and on {threads[0]}: "
                  f"{'the same to the bit' if same else 'DIFFERENT'}")
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["N", "nu", "quantity", "seeds", "ref_mean", "ref_stderr",
                    "head_mean", "head_stderr", "z", "ref_scatter_over_blocking",
                    "head_scatter_over_blocking", "ref_runs_without_plateau",
                    "head_runs_without_plateau", "head_rev", "ref_rev"])
        w.writerows(row + [head_rev, ref_rev] for row in rows)
    zs = [abs(r[8]) for r in rows if r[8] != ""]
    print(f"\n{len(zs)} comparisons: largest |z| {max(zs):.2f},"
          f" {sum(z > 2 for z in zs)} with |z| > 2 (about {0.046 * len(zs):.1f} expected"
          f" by chance for independent quantities; these are correlated),"
          f" {sum(z > FLAG for z in zs)} with |z| > {FLAG:g}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
