"""How separable are positives and negatives of a sim_eval dump, per 0.01 s window?

Offline check only (not used by the library or its tests). Write a dump first:

    git checkout fef72a3 && cargo run --release -p lsw-nn --example sim_eval -- --only moving --moving-trials 60 --dump /tmp/mas60
    (the sim_eval example was removed after that commit)
    python3 crates/lsw-nn/scripts/sim_context_separability.py /tmp/mas60

For every 960-sample window (positives: inside [impact - 0.5 s, impact - 0.2 s];
negatives: every window of the obstacle-free recordings) it takes the trailing 0.3 s
context, forms the carrier-relative context channels exactly as lsw-nn does
(degree-2 least-squares detrend, / (1e-3 * mean envelope), 960 block means; phase
deviation / 1e-3 rad), and fits scikit-learn classifiers on day 1, testing on day 2:
  * on |DFT| bins 0..39 (3.33 Hz each) of both context channels;
  * on the last 960 samples' statistics (what a 0.01 s window alone holds).
"""
import json
import sys

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.linear_model import LogisticRegression

W, C = 960, 28800
d = sys.argv[1].rstrip("/") + "/"
ix = json.load(open(d + "index.json"))
u = np.linspace(-1, 1, C)


def demod(ph, fc, fs):
    dp = np.diff(ph) - 2 * np.pi * fc / fs
    dp = (dp + np.pi) % (2 * np.pi) - np.pi
    return np.concatenate([[0], np.cumsum(dp)])


def carrier_relative(x, envelope):
    r = x - np.polyval(np.polyfit(u, x, 2), u)
    return r / (1e-3 * (abs(x.mean()) if envelope else 1.0))


X, Xw, Y = {1: [], 2: []}, {1: [], 2: []}, {1: [], 2: []}
for r in ix:
    pos = r["positive"] is not None
    a = np.fromfile(d + f"{r['i']}.env.f32", "<f4").astype(float)
    psi = demod(np.fromfile(d + f"{r['i']}.phase.f32", "<f4").astype(float), r["carrier"], r["fs"])
    ends = range(r["positive"][0] + W, r["positive"][1] + 1, W) if pos else range(C, r["len"] + 1, W)
    for e in list(ends)[::2]:
        re, rp = carrier_relative(a[e - C:e], True), carrier_relative(psi[e - C:e], False)
        ce, cp = re.reshape(W, -1).mean(1), rp.reshape(W, -1).mean(1)
        X[r["day"]].append(np.concatenate([np.abs(np.fft.rfft(ce))[:40], np.abs(np.fft.rfft(cp))[:40]]))
        we, wp = re[-W:], rp[-W:]
        t = np.linspace(-1, 1, W)
        Xw[r["day"]].append(np.concatenate([np.polyfit(t, we, 2), np.polyfit(t, wp, 2), [we.std(), wp.std()]]))
        Y[r["day"]].append(pos)
for name, F in [("0.3 s context |DFT|", X), ("0.01 s window only", Xw)]:
    xtr, xte = np.array(F[1]), np.array(F[2])
    ytr, yte = np.array(Y[1]), np.array(Y[2])
    for clf in [LogisticRegression(max_iter=5000, C=0.1), HistGradientBoostingClassifier(random_state=0)]:
        p = clf.fit(xtr, ytr).predict(xte)
        print(f"{name:22s} {type(clf).__name__:32s} acc {np.mean(p == yte):.4f} "
              f"TPR {np.mean(p[yte]):.4f} TNR {1 - np.mean(p[~yte]):.4f} ({yte.sum()} pos / {(~yte).sum()} neg)")
