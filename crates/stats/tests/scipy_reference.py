"""Prints the reference values pinned in crates/stats/tests/scipy.rs (run by hand, never by the tests).

    python3 -m venv ~/.cache/foftsim/scipy-venv && ~/.cache/foftsim/scipy-venv/bin/pip install scipy numpy
    ~/.cache/foftsim/scipy-venv/bin/python crates/stats/tests/scipy_reference.py

Data sets come from the same 64-bit LCG as `lcg()` in scipy.rs, values (state >> 40) / 2**24, exact in both.
"""
import numpy as np
import scipy
from scipy import stats

print("# numpy", np.__version__, "scipy", scipy.__version__)


def lcg(seed, n):
    s = seed
    out = []
    for _ in range(n):
        s = (s * 6364136223846793005 + 1442695040888963407) % 2**64
        out.append((s >> 40) / 2**24)
    return np.array(out)


def r(x):
    return repr(float(x))


print("## t quantiles")
for p, df in [(0.975, 1), (0.975, 2), (0.975, 5), (0.975, 30), (0.975, 1000), (0.025, 5), (0.975, 3),
              (0.975, 1999), (0.995, 7)]:
    print(f"stats.t.ppf({p}, {df}) = {r(stats.t.ppf(p, df))}")

print("## beta quantiles / Clopper-Pearson")
for k, n in [(0, 10), (10, 10), (3, 17), (973, 1000), (1, 2000), (1999, 2000)]:
    ci = stats.binomtest(k, n).proportion_ci(0.95, method="exact")
    lo = stats.beta.ppf(0.025, k, n - k + 1) if k > 0 else 0.0
    hi = stats.beta.ppf(0.975, k + 1, n - k) if k < n else 1.0
    print(f"binomtest({k}, {n}).proportion_ci(0.95, method='exact') = ({r(ci.low)}, {r(ci.high)})"
          f"  beta.ppf: ({r(lo)}, {r(hi)})")

print("## normal sf")
for z in [0.5, 1.96, 5.0, 10.0, 30.0]:
    print(f"special.ndtr(-{z}) = {r(scipy.special.ndtr(-z))}")

print("## descriptive")
x = lcg(1, 1000) * 10 - 3
ps = [0, 5, 25, 50, 75, 95, 100, 33.3, 99.9]
print("x = lcg(1, 1000) * 10 - 3")
print("np.mean(x) =", r(np.mean(x)), " np.std(x, ddof=1) =", r(np.std(x, ddof=1)))
print("np.percentile(x, ps) =", [r(v) for v in np.percentile(x, ps)])
print("stats.t.interval(0.95, 999, loc=np.mean(x), scale=stats.sem(x)) =",
      [r(v) for v in stats.t.interval(0.95, 999, loc=np.mean(x), scale=stats.sem(x))])
small = np.array([3.5, -1.25, 7.0, 0.5, 2.0, 2.0, 10.0])
print("small =", list(small))
print("np.percentile(small, ps) =", [r(v) for v in np.percentile(small, ps)])
print("np.std(small, ddof=1) =", r(np.std(small, ddof=1)), " np.mean =", r(np.mean(small)))
print("stats.t.interval(0.95, 6, loc=np.mean(small), scale=stats.sem(small)) =",
      [r(v) for v in stats.t.interval(0.95, 6, loc=np.mean(small), scale=stats.sem(small))])

print("## wilcoxon")


def w(name, a, b):
    res = stats.wilcoxon(a, b)
    d = a - b
    print(f"{name}: m={len(d)} zeros={int(np.sum(d == 0))} nonzero_unique={len(np.unique(np.abs(d[d != 0])))}"
          f" nonzero={int(np.sum(d != 0))} statistic={r(res.statistic)} pvalue={r(res.pvalue)}")


a8 = np.array([1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06])
b8 = np.array([0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14])
w("n8 (exact)", a8, b8)
w("n30 (exact)", lcg(2, 30), lcg(3, 30))
w("n50 (exact, boundary)", lcg(4, 50), lcg(5, 50))
w("n51 (normal, boundary)", lcg(4, 51), lcg(5, 51))
w("n1000 (normal)", lcg(6, 1000), lcg(7, 1000) + 0.02)
w("n1000 shifted (normal, small p)", lcg(6, 1000), lcg(7, 1000) + 0.15)
# ties: values on a grid of 1/8, m = 10 (permutation) and m = 40 (normal)
ta = np.floor(lcg(8, 40) * 8) / 8
tb = np.floor(lcg(9, 40) * 8) / 8 + 0.125
w("ties m10 (permutation)", ta[:10], tb[:10])
w("ties m40 (normal)", ta, tb)
# zeros: no ties among the nonzero, m = 12 (permutation) and m = 30 (normal)
za = lcg(10, 30)
zb = lcg(11, 30)
zb[[1, 4, 7]] = za[[1, 4, 7]]
w("zeros m12 (permutation)", za[:12], zb[:12])
w("zeros m30 (normal)", za, zb)
w("ties+zeros m13 (permutation, boundary)", ta[:13], np.where(np.arange(13) % 5 == 0, ta[:13], tb[:13]))
w("ties+zeros m14 (normal, boundary)", ta[:14], np.where(np.arange(14) % 5 == 0, ta[:14], tb[:14]))

print("## paired t interval of the mean difference")
pa, pb = lcg(12, 200), lcg(13, 200) * 1.1
res = stats.ttest_rel(pa, pb)
ci = res.confidence_interval(0.95)
print("pa, pb = lcg(12, 200), lcg(13, 200) * 1.1")
print("np.mean(pa - pb) =", r(np.mean(pa - pb)), " ttest_rel(pa, pb).confidence_interval(0.95) =",
      (r(ci.low), r(ci.high)))
print("stats.wilcoxon(pa, pb) =", r(stats.wilcoxon(pa, pb).statistic), r(stats.wilcoxon(pa, pb).pvalue))
