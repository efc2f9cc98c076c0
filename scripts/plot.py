#!/usr/bin/env python3
"""Render the PNGs of a `dtofsim run` output directory (`dtofsim plot DIR`).

Reads DIR/summary.json, DIR/histogram.csv, DIR/measurements.csv and, if
present, DIR/convergence.csv; writes

  DIR/histogram.png     the TDC histogram (all measurements): whole window on a
                        log scale and a zoom around the echo; the background
                        level, the true time of flight and each estimator's
                        mean time of flight marked; x in ns and TDC code
  DIR/measurements.png  per estimator, the distribution of the measured
                        distances with the truth, the truth +- 3 sigma window of
                        readout.required_precision (ground-truth correct
                        fraction) and the blind method's window (seed Fig. 9-10)
  DIR/convergence.png   (with convergence.csv) the figure with its +- stderr
                        band against shots and run time, and its relative
                        standard error with the 1/sqrt scaling

Each PNG is written to a temporary file and renamed. Exit codes: 0 success,
2 bad input or matplotlib missing (Debian: python3-matplotlib), 1 internal
error. The TDC-code axis assumes nominal codes of one LSB (no DNL/INL).
"""

import csv
import json
import math
import os
import sys
import tempfile

C = 299792458.0  # m/s
FWHM_TO_SIGMA = 1.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))  # 1/2.3548


class InputError(Exception):
    pass


def quantity(scene, key):
    """The SI value of a resolved scene key such as "2.5e-10 s" (0 if empty)."""
    text = str(scene.get(key, "")).strip()
    if not text:
        return 0.0
    try:
        return float(text.split()[0])
    except ValueError as e:
        raise InputError(f"summary.json: scene key {key} = '{text}' is not a quantity") from e


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise InputError(f"{path}: empty")
    return rows[0], rows[1:]


def save(fig, path):
    """Writes fig as PNG to path through a temporary file in the same folder."""
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix="." + os.path.basename(path) + ".", suffix=".partial")
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png", dpi=110)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


class Run:
    def __init__(self, d):
        self.dir = d
        with open(os.path.join(d, "summary.json")) as f:
            self.summary = json.load(f)
        s = self.summary
        try:
            self.scene = s["scene"]
            self.readout = s.get("readout", {})
            self.tof_s = float(s["budget"]["tof_s"])
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{d}/summary.json: missing or bad key {e}") from e
        self.latency_s = float(s.get("or_tree_latency_s", 0.0))
        self.true_t = self.tof_s + self.latency_s  # where the echo sits in the histogram
        self.lsb = quantity(self.scene, "tdc.lsb")
        if not self.lsb > 0:
            raise InputError(f"{d}/summary.json: tdc.lsb must be > 0")
        # The envelope's standard deviation (a pulse from a file: not known here).
        shape = self.scene.get("emitter.pulse.shape", "gaussian")
        fwhm = quantity(self.scene, "emitter.pulse.fwhm")
        sigma_laser = 0.0
        if not self.scene.get("emitter.pulse.file"):
            sigma_laser = fwhm * FWHM_TO_SIGMA if shape == "gaussian" else fwhm / math.sqrt(12)
        sigma_jitter = quantity(self.scene, "tdc.jitter_fwhm") * FWHM_TO_SIGMA
        # Expected echo width in the histogram (as the estimators' echo_sigma_s).
        self.sigma_e = math.sqrt(sigma_laser**2 + sigma_jitter**2 + self.lsb**2 / 12)
        self.calibration_m = quantity(self.scene, "readout.calibration_offset")
        self.truth_m = quantity(self.scene, "target.distance")
        self.req_m = quantity(self.scene, "readout.required_precision")
        self.blind_w = quantity(self.scene, "readout.blind_bin_width") or self.req_m / 2

    def estimated_t(self, distance_m):
        """Histogram time of a reported distance: undoes d = c t / 2 - offsets."""
        return 2.0 * (distance_m + self.calibration_m) / C + self.latency_s


def fmt_fraction(fr):
    if not isinstance(fr, dict):
        return "n/a"
    lo, hi = fr.get("interval_68", [fr["value"], fr["value"]])
    return f"{fr['value']:.3f} [{lo:.3f}, {hi:.3f}] ({fr.get('count', '?')}/{fr.get('of', '?')})"


def fmt_cm(fig, sign=""):
    """A figure in cm; "n/a (reason)" where summary.json has null (docs/outputs.md)."""
    if not isinstance(fig, dict) or fig.get("value") is None:
        return "n/a" + (f" ({fig['reason']})" if isinstance(fig, dict) and "reason" in fig else "")
    if fig.get("stderr") is None:
        return f"{fig['value'] * 100:{sign}.3g} cm (stderr n/a)"
    return f"{fig['value'] * 100:{sign}.3g} +- {fig['stderr'] * 100:.2g} cm"


def estimator_colors(names):
    base = {"peak": "tab:red", "centroid": "tab:blue", "matched_filter": "tab:green",
            "mean_timestamp": "tab:purple"}
    extra = ["tab:orange", "tab:brown", "tab:pink", "tab:olive"]
    return {n: base.get(n, extra[i % len(extra)]) for i, n in enumerate(names)}


def code_axis(ax, run):
    to_code = lambda t_ns: t_ns * 1e-9 / run.lsb
    to_ns = lambda k: k * run.lsb * 1e9
    top = ax.secondary_xaxis("top", functions=(to_code, to_ns))
    top.set_xlabel("TDC code")


def plot_histogram(run, plt, np):
    header, rows = read_csv(os.path.join(run.dir, "histogram.csv"))
    if header[:2] != ["code", "count"]:
        raise InputError(f"{run.dir}/histogram.csv: header must be code,count")
    codes = np.array([int(r[0]) for r in rows])
    counts = np.array([float(r[1]) for r in rows])
    if len(codes) == 0:
        raise InputError(f"{run.dir}/histogram.csv: no codes")
    edges_ns = np.append(codes, codes[-1] + 1) * run.lsb * 1e9
    centres_s = (codes + 0.5) * run.lsb
    t_true_ns = run.true_t * 1e9
    sig_ns = run.sigma_e * 1e9

    # Background near the echo: a weighted exponential fit to the codes 5 to 15
    # sigma_e either side of the true echo. First-event pile-up makes a constant
    # background decay as exp(-rate t) in a first-event histogram, so a flat mean
    # of the flanks would sit above the level under a decaying echo; without
    # pile-up the fit is flat. Falls back to the mean if fewer than 3 flank
    # codes have counts.
    off = np.abs(centres_s - run.true_t)
    flank = (off > 5 * run.sigma_e) & (off <= 15 * run.sigma_e)
    if not flank.any():
        flank = off > 5 * run.sigma_e
    bg_t = bg_y = bg_label = None
    if flank.any():
        idx = np.nonzero(flank)[0]
        span = slice(idx[0], idx[-1] + 1)
        bg_t = centres_s[span] * 1e9
        fit = flank & (counts > 0)
        if fit.sum() >= 3 and len(set(np.round(centres_s[fit] / run.lsb))) >= 3:
            x = centres_s[fit] * 1e9 - t_true_ns
            slope, icept = np.polyfit(x, np.log(counts[fit]), 1, w=np.sqrt(counts[fit]))
            bg_y = np.exp(icept + slope * (bg_t - t_true_ns))
            at = math.exp(icept)
            bg_label = (f"background: exponential fit to codes 5-15 $\\sigma_e$ from the echo "
                        f"({at:.4g} at the echo, {slope:+.3g}/ns)")
        else:
            at = counts[flank].mean()
            bg_y = np.full_like(bg_t, at)
            bg_label = f"background: mean of codes 5-15 $\\sigma_e$ from the echo ({at:.4g})"

    names = list(run.readout.keys())
    colors = estimator_colors(names)
    estimates = []
    for n in names:
        d = run.readout[n].get("distance_m", {})
        det = run.readout[n].get("detected_fraction", {}).get("count", 1)
        if det and d.get("value") is not None:
            estimates.append((n, run.estimated_t(float(d["value"])) * 1e9, float(d["value"])))

    fig, axes = plt.subplots(2, 1, figsize=(10, 8.5), constrained_layout=True)
    zoom_lo = max(edges_ns[0], t_true_ns - 15 * sig_ns)
    zoom_hi = min(edges_ns[-1], t_true_ns + 15 * sig_ns)
    for i, ax in enumerate(axes):
        ax.stairs(counts, edges_ns, color="0.25", fill=True, alpha=0.35, label="counts")
        ax.stairs(counts, edges_ns, color="0.15", linewidth=0.8)
        if bg_y is not None:
            ax.plot(bg_t, bg_y, color="tab:orange", linewidth=2, label=bg_label)
        ax.axvline(t_true_ns, color="black", linewidth=1.8,
                   label=f"true time of flight {t_true_ns:.3f} ns"
                   + (f" (incl. {run.latency_s * 1e9:.3g} ns OR-tree latency)" if run.latency_s else ""))
        for n, t_ns, d in estimates:
            ax.axvline(t_ns, color=colors[n], linestyle="--", linewidth=1.4,
                       label=f"{n}: {t_ns:.3f} ns (mean distance {d:.4g} m)")
        ax.set_xlabel("time since laser shot [ns]")
        ax.set_ylabel("counts per code")
        code_axis(ax, run)
        if i == 0:
            ax.set_xlim(edges_ns[0], edges_ns[-1])
            if (counts > 0).any():
                ax.set_yscale("log")
                floor = 0.5 if bg_y is None or not bg_y.min() > 0 else min(0.5, bg_y.min() / 2)
                ax.set_ylim(floor, counts.max() * 2)
            ax.set_title(f"TDC histogram, {run.summary.get('shots', '?')} shots "
                         f"({run.summary.get('measurements', '?')} measurements): whole window, log scale")
            ax.legend(fontsize=8, loc="best", framealpha=0.9)
        else:
            ax.set_xlim(zoom_lo, zoom_hi)
            sel = (edges_ns[1:] > zoom_lo) & (edges_ns[:-1] < zoom_hi)
            ymax = counts[sel].max() if sel.any() else 1
            ax.set_ylim(0, max(ymax, bg_y.max() if bg_y is not None else 0, 1) * 1.15)
            ax.set_title(f"around the true echo (+- 15 $\\sigma_e$, $\\sigma_e$ = {sig_ns * 1e3:.0f} ps), "
                         "linear scale")
    save(fig, os.path.join(run.dir, "histogram.png"))
    plt.close(fig)


def blind_window(dist, w, req):
    """The blind method of docs/readout.md: highest bin of width w anchored at 0,
    centroid over +- 2N bins, window centroid +- N w, N = ceil(3 req / w)."""
    if not dist or not w > 0:
        return None
    n = math.ceil(3 * req / w - 1e-9)
    bins = {}
    for d in dist:
        k = math.floor(d / w)
        bins[k] = bins.get(k, 0) + 1
    top = min(k for k, v in bins.items() if v == max(bins.values()))
    num = den = 0.0
    for k in range(top - 2 * n, top + 2 * n + 1):
        v = bins.get(k, 0)
        num += v * (k + 0.5) * w
        den += v
    c = num / den
    return c, n * w


def plot_measurements(run, plt, np):
    header, rows = read_csv(os.path.join(run.dir, "measurements.csv"))
    cols = [(i, h[:-2]) for i, h in enumerate(header) if h.endswith("_m")]
    if not cols:
        raise InputError(f"{run.dir}/measurements.csv: no <estimator>_m column")
    colors = estimator_colors([n for _, n in cols])
    ncol = 1 if len(cols) == 1 else 2
    nrow = math.ceil(len(cols) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 4.3 * nrow), squeeze=False,
                             constrained_layout=True)
    req, truth = run.req_m, run.truth_m
    for ax in axes.flat[len(cols):]:
        ax.set_visible(False)
    for ax, (i, name) in zip(axes.flat, cols):
        dist = [float(r[i]) for r in rows if i < len(r) and r[i] != ""]
        a = run.readout.get(name, {})
        lo = min(dist + [truth - 3 * req])
        hi = max(dist + [truth + 3 * req])
        # Bins of the blind method's width where that keeps the plot readable.
        w = run.blind_w if run.blind_w > 0 and (hi - lo) / run.blind_w <= 400 else (hi - lo) / 120 or 1e-3
        start = math.floor(lo / w) * w
        nb = max(1, math.ceil((hi - start) / w))
        edges = start + w * np.arange(nb + 1)
        if dist:
            ax.hist(dist, bins=edges, color=colors[name], alpha=0.8, zorder=3,
                    label=f"{len(dist)} measurements")
        ax.axvspan(truth - 3 * req, truth + 3 * req, color="tab:green", alpha=0.18,
                   label=f"truth +- 3 $\\sigma_{{req}}$ ($\\sigma_{{req}}$ = {req * 100:.3g} cm)")
        ax.axvline(truth, color="black", linewidth=1.6, label=f"truth {truth:.4g} m")
        bw = blind_window(dist, run.blind_w, req)
        if bw:
            c, half = bw
            ax.axvspan(c - half, c + half, facecolor="tab:orange", alpha=0.12, zorder=0)
            ax.axvline(c - half, color="tab:orange", linestyle="--", linewidth=1.2,
                       label=f"blind window {c:.4g} m +- {half * 100:.3g} cm")
            ax.axvline(c + half, color="tab:orange", linestyle="--", linewidth=1.2)
        text = (f"precision {fmt_cm(a.get('precision_m'))}\n"
                f"accuracy {fmt_cm(a.get('accuracy_m'), '+')}\n"
                f"correct (truth) {fmt_fraction(a.get('correct_fraction'))}\n"
                f"correct (blind) {fmt_fraction(a.get('correct_fraction_blind'))}\n"
                f"detected {fmt_fraction(a.get('detected_fraction'))}")
        ax.text(0.02, 0.97, text, transform=ax.transAxes, va="top", ha="left", fontsize=7.5,
                family="monospace", bbox=dict(facecolor="white", alpha=0.85, edgecolor="0.7"))
        ax.set_title(name)
        ax.set_xlabel("measured distance [m]")
        ax.set_ylabel(f"measurements per {w * 1000:.3g} mm")
        ax.set_xlim(start - w, edges[-1] + w)
        ymax = ax.get_ylim()[1]
        ax.set_ylim(0, ymax * 1.9)  # room for the text box and the legend
        ax.legend(fontsize=7, loc="upper right")
    save(fig, os.path.join(run.dir, "measurements.png"))
    plt.close(fig)


def plot_convergence(run, plt, np):
    path = os.path.join(run.dir, "convergence.csv")
    header, rows = read_csv(path)
    need = ["shots", "runtime_s", "estimator", "value", "stderr"]
    if header[:5] != need:
        raise InputError(f"{path}: header must be {','.join(need)}")
    series = {}
    for r in rows:
        series.setdefault(r[2], []).append((float(r[0]), float(r[1]), float(r[3]), float(r[4])))
    colors = estimator_colors(list(series))
    # convergence.csv does not name its figure: it is the one whose final value
    # in summary.json equals the last row (the final assessment).
    figure = "figure"
    for cand in ("precision_m", "distance_m", "accuracy_m", "correct_fraction",
                 "correct_fraction_blind", "detected_fraction"):
        if series and all(isinstance(run.readout.get(n, {}).get(cand), dict)
                          and run.readout[n][cand].get("value") is not None
                          and math.isclose(run.readout[n][cand]["value"], pts[-1][2],
                                           rel_tol=1e-12, abs_tol=1e-15)
                          for n, pts in series.items()):
            figure = cand
            break
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    for name, pts in series.items():
        a = np.array(pts)
        shots, rt, val, se = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
        for col, x in enumerate((shots, rt)):
            ax = axes[0][col]
            ax.plot(x, val, color=colors[name], linewidth=1.2, label=name)
            ax.fill_between(x, val - se, val + se, color=colors[name], alpha=0.25, linewidth=0)
            ax = axes[1][col]
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = np.where(val != 0, se / np.abs(val), np.nan)
            ok = np.isfinite(rel) & (rel > 0) & (x > 0)
            ax.plot(x[ok], rel[ok], color=colors[name], linewidth=1.2,
                    label=f"{name}: {rel[ok][-1]:.3g} at the end" if ok.any() else name)
            if ok.sum() >= 2:  # 1/sqrt(x) through the last point
                xr = np.array([x[ok][0], x[ok][-1]])
                ax.plot(xr, rel[ok][-1] * np.sqrt(x[ok][-1] / xr), color=colors[name],
                        linestyle=":", linewidth=1)
    for col, xl in enumerate(("shots", "run time [s]")):
        axes[0][col].set_xscale("log")
        axes[0][col].set_xlabel(xl)
        axes[0][col].set_ylabel(f"{figure} +- stderr")
        axes[0][col].legend(fontsize=8)
        axes[1][col].set_xscale("log")
        axes[1][col].set_yscale("log")
        axes[1][col].set_xlabel(xl)
        axes[1][col].set_ylabel(f"relative standard error of {figure}")
        axes[1][col].legend(fontsize=8, title="dotted: 1/sqrt scaling", title_fontsize=8)
        axes[1][col].grid(True, which="both", alpha=0.3)
    axes[0][0].set_title("convergence against shots")
    axes[0][1].set_title("convergence against run time")
    save(fig, os.path.join(run.dir, "convergence.png"))
    plt.close(fig)


def main(argv):
    if len(argv) != 2 or argv[1] in ("-h", "--help"):
        sys.stderr.write("usage: plot.py DIR   (a `dtofsim run --out DIR` directory)\n")
        return 2
    d = argv[1]
    missing = [f for f in ("summary.json", "histogram.csv", "measurements.csv")
               if not os.path.isfile(os.path.join(d, f))]
    if missing:
        sys.stderr.write(f"plot: {d} lacks {', '.join(missing)} (write it with `dtofsim run SCENE --out {d}`)\n")
        return 2
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError as e:
        sys.stderr.write(f"plot: {sys.executable} cannot import {e.name}: install the Debian package "
                         "python3-matplotlib (apt-get install python3-matplotlib)\n")
        return 2
    try:
        run = Run(d)
        written = []
        plot_histogram(run, plt, np)
        written.append("histogram.png")
        plot_measurements(run, plt, np)
        written.append("measurements.png")
        if os.path.isfile(os.path.join(d, "convergence.csv")):
            plot_convergence(run, plt, np)
            written.append("convergence.png")
    except (InputError, json.JSONDecodeError, ValueError, IndexError) as e:
        sys.stderr.write(f"plot: error: {e}\n")
        return 2
    print("wrote " + ", ".join(os.path.join(d, w) for w in written))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
