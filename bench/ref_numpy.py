#!/usr/bin/python3
"""Reference (c): a vectorised NumPy model with the shot-level semantics of
dtofsim for the Fig. 15 pixel (stimuli/tontini2020_fig15.toml). Used only to
compare speed against; no dtofsim code.

    ref_numpy.py SHOTS BACKGROUND_HZ SEED [SIGNAL_PER_PULSE TOF_S] > histogram.csv

Vectorised over shots x SPADs; the only Python loops are over the k-th photon
of a SPAD and the k-th detection of a pixel (a few dozen at 1 Gcps).
"""
import sys

import numpy as np

SPADS, DEAD, DCR = 8, 15e-9, 6.8e3
PULSE, MIN_PULSE, MIN_GAP = 1e-9, 200e-12, 200e-12
LATENCY = MIN_PULSE + MIN_GAP
COINC = 2.3e-9
LSB, CODES, DNL_EVEN = 250e-12, 256, 0.1
WINDOW = LSB * CODES
FWHM = 2.3548200450309493
JITTER, LASER = 1500e-12 / FWHM, 250e-12 / FWHM
CHUNK = 20000  # shots at a time (bounded memory)


def sorted_rows(values, valid):
    """Each row's valid values sorted first, the rest +inf; columns trimmed."""
    v = np.where(valid, values, np.inf)
    v.sort(axis=-1)
    keep = np.isfinite(v).any(axis=tuple(range(v.ndim - 1)))
    return v[..., : max(1, keep.sum())]


def chunk(rng, shots, lam, n_echo, tof):
    # Photons of each SPAD: background + dark (Poisson of rate lam on the window),
    # and the echo (Poisson count, Gaussian times).
    nb = rng.poisson(lam * WINDOW, (shots, SPADS))
    kb = max(1, nb.max())
    bg = rng.uniform(0, WINDOW, (shots, SPADS, kb))
    ne = rng.poisson(n_echo, (shots, SPADS))
    ke = max(1, ne.max())
    echo = rng.normal(tof, LASER, (shots, SPADS, ke))
    cols_b, cols_e = np.arange(kb), np.arange(ke)
    valid = np.concatenate([cols_b < nb[..., None],
                            (cols_e < ne[..., None]) & (echo > 0) & (echo < WINDOW)], axis=-1)
    photons = sorted_rows(np.concatenate([bg, echo], axis=-1), valid)
    # Active quenching from the stationary start state.
    p_dead = lam * DEAD / (1 + lam * DEAD)
    dead = np.where(rng.uniform(size=(shots, SPADS)) <= p_dead,
                    DEAD * rng.uniform(size=(shots, SPADS)), 0.0)
    fired = np.zeros(photons.shape, bool)
    for k in range(photons.shape[-1]):
        t = photons[..., k]
        f = t >= dead  # +inf marks no photon: never below WINDOW
        f &= t < WINDOW
        fired[..., k] = f
        dead = np.where(f, t + DEAD, dead)
    det = sorted_rows(photons.reshape(shots, -1), fired.reshape(shots, -1))
    # OR-tree, coincidence N = 2 on its rises, TDC stopped by the first trigger.
    end = np.full(shots, -np.inf)
    prev = np.full(shots, -np.inf)
    stop = np.full(shots, np.inf)
    triggers = 0
    for k in range(det.shape[1]):
        s = det[:, k]
        new = np.isfinite(s) & (s >= end + MIN_GAP)
        end = np.where(new, s + PULSE, np.maximum(end, np.where(np.isfinite(s), s + PULSE, end)))
        rise = s + LATENCY
        trig = new & (rise - prev <= COINC)
        triggers += int(trig.sum())
        stop = np.where(trig & np.isinf(stop), prev, stop)
        prev = np.where(new, rise, prev)
    stopped = np.isfinite(stop)
    t = (stop[stopped] + rng.normal(0, JITTER, stopped.sum())) / LSB
    t = t[(t >= 0) & (t < CODES)]
    code = np.floor(t).astype(int)
    code -= ((code % 2 == 1) & (t - code < DNL_EVEN)).astype(int)
    return stopped.sum(), int(np.isfinite(det).sum()), triggers, np.bincount(code, minlength=CODES)


def main():
    if len(sys.argv) < 4:
        sys.exit(f"usage: {sys.argv[0]} SHOTS BACKGROUND_HZ SEED [SIGNAL_PER_PULSE TOF_S]")
    shots, background, seed = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    signal = float(sys.argv[4]) if len(sys.argv) > 4 else 0.10378317228587017
    tof = float(sys.argv[5]) if len(sys.argv) > 5 else 1.2675435617529778e-08
    rng = np.random.default_rng(seed)
    lam = background / SPADS + DCR
    hist = np.zeros(CODES, np.int64)
    stopped = detections = triggers = 0
    for start in range(0, shots, CHUNK):
        s, d, t, h = chunk(rng, min(CHUNK, shots - start), lam, signal / SPADS, tof)
        stopped, detections, triggers, hist = stopped + s, detections + d, triggers + t, hist + h
    out = ["code,count"] + [f"{k},{c}" for k, c in enumerate(hist)]
    print("\n".join(out))
    print(f"detected_fraction {stopped / shots:.6f} detections_per_shot {detections / shots:.4f} "
          f"triggers_per_shot {triggers / shots:.5f}", file=sys.stderr)


if __name__ == "__main__":
    main()
