#!/usr/bin/env python3
"""scipy reference timings for the lsw-dsp band-pass + analytic-signal benchmark.

Times the same work as benches/filters (criterion group "bandpass+*_analytic"):
  block300  one 300-sample block in a streaming loop: sosfilt with zi state, then
            scipy.signal.hilbert of the block
  second    96 000 samples (one second at 96 kHz) as 320 such blocks in a loop
  batch     96 000 samples in one sosfilt call + hilbert on a (320, 300) array (axis=1):
            scipy's most favourable, non-streaming form

Prints the median over repeats in microseconds and in samples per second.
Run: python3 crates/lsw-dsp/benches/scipy_reference.py
"""
import statistics
import time

import numpy as np
import scipy
from scipy import signal

FS = 96000
L = 300
SECOND = 96000


def test_signal(n):
    i = np.arange(n)
    t = i / FS
    noise = ((i * 2654435761) % 1000) / 500.0 - 1.0
    return (0.5 * np.cos(2 * np.pi * 19000 * t) + 0.1 * np.sin(2 * np.pi * 30000 * t)
            + 0.01 * noise).astype(np.float32)


def median_time(fn, repeats, inner):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return statistics.median(times)


def main():
    sos = signal.butter(4, [18000, 20000], btype="bandpass", fs=FS, output="sos")
    x = test_signal(SECOND)
    zi = np.zeros((sos.shape[0], 2))
    state = {"zi": zi}
    block = x[:L]

    def one_block():
        y, state["zi"] = signal.sosfilt(sos, block, zi=state["zi"])
        return signal.hilbert(y)

    blocks = x.reshape(-1, L)

    def one_second():
        zi = state["zi"]
        out = []
        for b in blocks:
            y, zi = signal.sosfilt(sos, b, zi=zi)
            out.append(signal.hilbert(y))
        state["zi"] = zi
        return out

    def batch():
        y = signal.sosfilt(sos, x)
        return signal.hilbert(y.reshape(-1, L), axis=1)

    print(f"scipy {scipy.__version__}, numpy {np.__version__}")
    for name, fn, n, repeats, inner in [
        ("block300", one_block, L, 15, 400),
        ("second", one_second, SECOND, 15, 3),
        ("batch", batch, SECOND, 15, 5),
    ]:
        fn()
        t = median_time(fn, repeats, inner)
        print(f"{name:9s} median {t * 1e6:10.1f} us   {n / t / 1e6:8.3f} Msamples/s")


if __name__ == "__main__":
    main()
