#!/usr/bin/env python3
"""Render the PNGs of a `dtofsim run` output directory (`dtofsim plot DIR`).

Reads DIR/summary.json, DIR/histogram.csv, DIR/measurements.csv and, if
present, DIR/convergence.csv; writes

  DIR/histogram.png     the TDC histogram (all measurements): whole window on a
                        log scale and a zoom around the echo; the background
                        level, the true time of flight and each estimator's
                        mean time of flight marked; x in ns and TDC code
  DIR/measurements.png  per estimator, the distribution of the measured
                        distances (one bin width for all estimators, an x-range
                        that shows the data) with the truth, the truth +- 3 sigma
                        window of readout.required_precision (ground-truth
                        correct fraction) and the blind method's window (seed
                        Fig. 9-10, as summary.json's readout.*.blind_window
                        gives it); a truth off the shown range is an arrow at
                        the edge
  DIR/convergence.png   (with convergence.csv) the figure with its +- stderr
                        band against shots and run time, and its relative
                        standard error with the 1/sqrt scaling and the target
                        (--target-rel-error) when summary.json records it

Legends sit in a row of their own or in head room kept free of data, so they
never cover data. A figure that could not be estimated ({"value": null,
"reason": ...} in summary.json) is shown as "n/a (reason)". Columns of the CSV
files are found by their header names. Each PNG is written to a temporary file
and renamed. Exit codes: 0 success, 2 bad input or matplotlib missing (Debian:
python3-matplotlib), 1 internal error. The TDC-code axis assumes nominal codes
of one LSB (bin edges from histogram.csv's lower_s/upper_s, when present, place
the counts).
"""

import csv
import json
import math
import os
import sys
import tempfile

C = 299792458.0  # m/s
FWHM_TO_SIGMA = 1.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))  # 1/2.3548
ESTIMATOR_STYLES = ["-", "--", "-.", (0, (6, 1.5, 1, 1.5, 1, 1.5))]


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


def read_csv(path, need):
    """Header and rows of a CSV file, and the index of each column named in need."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise InputError(f"{path}: empty")
    header = [h.strip() for h in rows[0]]
    col = {h: i for i, h in enumerate(header)}
    missing = [n for n in need if n not in col]
    if missing:
        raise InputError(f"{path}: header {','.join(header)} lacks the column {', '.join(missing)}")
    return header, rows[1:], col


def cell(path, rows, r, i, name, empty_ok=False):
    """The number in row r (0-based after the header), column i; NaN for an
    empty cell (or "null"/"nan") if empty_ok."""
    text = rows[r][i].strip() if i < len(rows[r]) else ""
    if text.lower() in ("", "null", "nan"):
        if empty_ok:
            return math.nan
        raise InputError(f"{path}: line {r + 2}, column {name}: empty")
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{path}: line {r + 2}, column {name}: '{text}' is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{path}: line {r + 2}, column {name}: '{text}' is not finite")
    return v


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


def figure_value(fj):
    """(value, stderr, reason) of a summary.json figure: {"value", "stderr"}, or
    {"value": null, "stderr": null, "reason": "..."} when it could not be
    estimated (value None and the reason)."""
    if not isinstance(fj, dict) or "value" not in fj:
        return None, None, "not in summary.json"
    if fj["value"] is None:
        return None, None, str(fj.get("reason") or "not estimated")
    se = fj.get("stderr")
    return float(fj["value"]), (None if se is None else float(se)), None


def fmt_figure(fj, scale, unit, signed=False):
    v, se, why = figure_value(fj)
    if v is None:
        return f"n/a ({why})"
    text = f"{v * scale:+.3g}" if signed else f"{v * scale:.3g}"
    return text + (f" +- {se * scale:.2g}" if se is not None else "") + f" {unit}"


def fmt_fraction(fr):
    v, _, why = figure_value(fr)
    if v is None:
        return f"n/a ({why})"
    lo, hi = fr.get("interval_68") or [v, v]
    return f"{v:.3f} [{lo:.3f}, {hi:.3f}] ({fr.get('count', '?')}/{fr.get('of', '?')})"


def recorded_target(summary):
    """The --target-rel-error of the run (summary.json `convergence`), or None."""
    t = (summary.get("convergence") or {}).get("target_rel_error")
    ok = isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t) and t > 0
    return float(t) if ok else None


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
        # The blind method's bin width, as the run used it (0: not recorded).
        self.blind_w = next((float(a["blind_window"]["bin_width_m"]) for a in self.readout.values()
                             if isinstance(a.get("blind_window"), dict)), 0.0)

    def estimated_t(self, distance_m):
        """Histogram time of a reported distance: undoes d = c t / 2 - offsets."""
        return 2.0 * (distance_m + self.calibration_m) / C + self.latency_s

    def blind_window(self, name):
        """(centroid, half-width) of an estimator's blind window, as the run
        computed it (docs/readout.md), or None when it has none."""
        w = self.readout.get(name, {}).get("blind_window")
        if not isinstance(w, dict) or w.get("centroid_m") is None:
            return None
        return float(w["centroid_m"]), float(w["half_width_m"])

    def distance(self, name):
        """(mean distance, None) of an estimator, or (None, why) when there is none."""
        a = self.readout.get(name, {})
        if a.get("detected_fraction", {}).get("count", 1) == 0:
            return None, "no measurement detected the target"
        v, _, why = figure_value(a.get("distance_m"))
        return v, why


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


def with_legend_row(plt, nrows, ncols, panel_size, n_entries, legend_cols):
    """A figure of nrows x ncols panels and, below them, an axes of its own for
    the legend (sized for n_entries in legend_cols columns), so no legend lies
    on data. Returns (fig, panels[nrows][ncols], legend_axes)."""
    w, h = panel_size
    legend_h = 0.35 + 0.2 * math.ceil(n_entries / legend_cols)
    fig = plt.figure(figsize=(w * ncols, h * nrows + legend_h), constrained_layout=True)
    gs = fig.add_gridspec(nrows + 1, ncols, height_ratios=[h] * nrows + [legend_h])
    panels = [[fig.add_subplot(gs[r, c]) for c in range(ncols)] for r in range(nrows)]
    leg = fig.add_subplot(gs[nrows, :])
    leg.axis("off")
    return fig, panels, leg


def no_data(ax, text):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=14,
            color="0.3", bbox=dict(facecolor="white", edgecolor="0.6"))


def read_histogram(run, np):
    path = os.path.join(run.dir, "histogram.csv")
    _, rows, col = read_csv(path, ["code", "count"])
    if not rows:
        raise InputError(f"{path}: no codes")
    codes = np.array([cell(path, rows, r, col["code"], "code") for r in range(len(rows))])
    counts = np.array([cell(path, rows, r, col["count"], "count") for r in range(len(rows))])
    if (counts < 0).any():
        raise InputError(f"{path}: line {int(np.argmax(counts < 0)) + 2}, column count: negative")
    if "lower_s" in col and "upper_s" in col:  # the codes' bin edges (they differ with DNL)
        lower = np.array([cell(path, rows, r, col["lower_s"], "lower_s") for r in range(len(rows))])
        upper = np.array([cell(path, rows, r, col["upper_s"], "upper_s") for r in range(len(rows))])
        if not (upper > lower).all():
            raise InputError(f"{path}: line {int(np.argmax(upper <= lower)) + 2}: upper_s must exceed lower_s")
    else:
        lower, upper = codes * run.lsb, (codes + 1) * run.lsb
    return codes, counts, lower, upper


def histogram_figure(run, plt, np):
    codes, counts, lower, upper = read_histogram(run, np)
    left_ns, width_ns = lower * 1e9, (upper - lower) * 1e9
    window = (left_ns.min(), (upper * 1e9).max())
    centres_s = (lower + upper) / 2
    t_true_ns = run.true_t * 1e9
    sig_ns = run.sigma_e * 1e9
    empty = not (counts > 0).any()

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
    if flank.any() and not empty:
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
    estimates, missing = [], []
    for n in names:
        d, why = run.distance(n)
        if d is None:
            missing.append((n, why))
        else:
            estimates.append((n, run.estimated_t(d) * 1e9, d))

    zoom = (max(window[0], t_true_ns - 15 * sig_ns), min(window[1], t_true_ns + 15 * sig_ns))
    n_entries = 3 + len(names) + (bg_y is not None)
    fig, panels, leg_ax = with_legend_row(plt, 2, 1, (10, 3.9), n_entries, 2)
    ax_log, ax_zoom = panels[0][0], panels[1][0]
    for ax in (ax_log, ax_zoom):
        if not empty:
            # Bars, not a filled step path: path simplification drops steps of
            # a long filled outline and leaves blank codes.
            ax.bar(left_ns, counts, width=width_ns, align="edge", color="0.72", linewidth=0,
                   label="counts")
            ax.stairs(counts, np.append(left_ns, left_ns[-1] + width_ns[-1]), color="0.15",
                      linewidth=0.7)
        if bg_y is not None:
            ax.plot(bg_t, bg_y, color="tab:orange", linewidth=2, label=bg_label)
        ax.axvline(t_true_ns, color="black", linewidth=1.8,
                   label=f"true time of flight {t_true_ns:.3f} ns"
                   + (f" (incl. {run.latency_s * 1e9:.3g} ns OR-tree latency)" if run.latency_s else ""))
        for i, (n, t_ns, d) in enumerate(estimates):
            ax.axvline(t_ns, color=colors[n], linestyle=ESTIMATOR_STYLES[i % 4], linewidth=1.4,
                       label=f"{n}: {t_ns:.3f} ns (mean distance {d:.4g} m)")
        for n, why in missing:
            ax.plot([], [], color=colors[n], linestyle="--", label=f"{n}: n/a ({why})")
        ax.set_xlabel("time since laser shot [ns]")
        ax.set_ylabel("counts per code")
        code_axis(ax, run)
        if empty:
            ax.set_ylim(0, 1)
            no_data(ax, "no counts")

    ax_log.set_xlim(*window)
    if not empty:
        ax_log.set_yscale("log")
        floor = 0.5 if bg_y is None or not bg_y.min() > 0 else min(0.5, bg_y.min() / 2)
        ax_log.set_ylim(floor, counts.max() * 2)
    ax_log.set_title(f"TDC histogram, {run.summary.get('shots', '?')} shots "
                     f"({run.summary.get('measurements', '?')} measurements): whole window"
                     + ("" if empty else ", log scale"))
    ax_zoom.set_xlim(*zoom)
    if not empty:
        sel = (left_ns + width_ns > zoom[0]) & (left_ns < zoom[1])
        ymax = counts[sel].max() if sel.any() else 1
        ax_zoom.set_ylim(0, max(ymax, bg_y.max() if bg_y is not None else 0, 1) * 1.15)
    outside = [n for n, t_ns, _ in estimates if not zoom[0] <= t_ns <= zoom[1]]
    ax_zoom.set_title(f"around the true echo (+- 15 $\\sigma_e$, $\\sigma_e$ = {sig_ns * 1e3:.0f} ps), "
                      "linear scale"
                      + ("\nestimates outside this range (see the panel above): "
                         + ("all" if len(outside) == len(estimates) else ", ".join(outside))
                         if outside else ""))
    handles, labels = ax_log.get_legend_handles_labels()
    leg_ax.legend(handles, labels, loc="upper center", ncol=2, fontsize=8.5, frameon=False)
    return fig


def nice_width(x):
    """The smallest of 1, 2, 5 x 10^k that is >= x."""
    e = math.floor(math.log10(x))
    for m in (1, 2, 5, 10):
        if m * 10**e >= x * (1 - 1e-9):
            return m * 10**e
    return 10 ** (e + 1)


def common_bin_width(dists, blind_w):
    """One bin width for every estimator: the blind method's width where the
    widest spread of distances fits in 200 such bins, else a 1-2-5 width that
    puts that spread in about 100 bins."""
    span = max((max(d) - min(d) for d in dists if d), default=0.0)
    if blind_w > 0 and span <= 200 * blind_w:
        return blind_w
    return nice_width(span / 100)


def distance_range(dist, w, truth, req):
    """The x-range of one panel: the data with two bins either side (at least
    20 bins), widened to the truth +- 3 req when that is at most doubles it."""
    if not dist:
        half = max(6 * req, 10 * w)
        return truth - half, truth + half
    lo = math.floor(min(dist) / w) * w - 2 * w
    hi = (math.floor(max(dist) / w) + 1) * w + 2 * w
    if hi - lo < 20 * w:
        mid = (lo + hi) / 2
        lo, hi = mid - 10 * w, mid + 10 * w
    t_lo, t_hi = min(lo, truth - 3 * req), max(hi, truth + 3 * req)
    if t_hi - t_lo <= 2 * (hi - lo):
        lo, hi = t_lo - w, t_hi + w
    return lo, hi


def measurements_figure(run, plt, np):
    from matplotlib.ticker import MaxNLocator
    path = os.path.join(run.dir, "measurements.csv")
    header, rows, _ = read_csv(path, [])
    cols = [(i, h[:-2]) for i, h in enumerate(header) if h.endswith("_m")]
    if not cols:
        raise InputError(f"{path}: no <estimator>_m column")
    dists = [[v for v in (cell(path, rows, r, i, header[i], empty_ok=True) for r in range(len(rows)))
              if not math.isnan(v)] for i, _ in cols]
    colors = estimator_colors([n for _, n in cols])
    req, truth = run.req_m, run.truth_m
    w = common_bin_width(dists, run.blind_w)
    ncol = 1 if len(cols) == 1 else 2
    nrow = math.ceil(len(cols) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 4.3 * nrow), squeeze=False,
                             constrained_layout=True)
    for ax in axes.flat[len(cols):]:
        ax.set_visible(False)
    fig.suptitle(f"measured distances, {len(rows)} measurements, bins of {w * 1000:.3g} mm "
                 "for every estimator")
    boxes = []
    for ax, (_, name), dist in zip(axes.flat, cols, dists):
        a = run.readout.get(name, {})
        lo, hi = distance_range(dist, w, truth, req)
        top = 1
        if dist:
            start = math.floor(min(dist) / w) * w
            edges = start + w * np.arange(math.floor((max(dist) - start) / w) + 2)
            n, _, _ = ax.hist(dist, bins=edges, color=colors[name], alpha=0.8, zorder=3,
                              label=f"{len(dist)} distance{'s' if len(dist) > 1 else ''}")
            top = n.max()
        else:
            no_data(ax, "no distance: no measurement\ndetected the target")
        ax.set_xlim(lo, hi)
        if lo <= truth <= hi:
            ax.axvspan(truth - 3 * req, truth + 3 * req, color="tab:green", alpha=0.18,
                       label=f"truth +- 3 $\\sigma_{{req}}$ ($\\sigma_{{req}}$ = {req * 100:.3g} cm)")
            ax.axvline(truth, color="black", linewidth=1.6, label=f"truth {truth:.4g} m")
        bw = run.blind_window(name)
        if bw:
            c, half = bw
            ax.axvspan(c - half, c + half, facecolor="tab:orange", alpha=0.12, zorder=0)
            ax.axvline(c - half, color="tab:orange", linestyle="--", linewidth=1.2,
                       label=f"blind window {c:.4g} m +- {half * 100:.3g} cm")
            ax.axvline(c + half, color="tab:orange", linestyle="--", linewidth=1.2)
        _, why = run.distance(name)
        spread = (lambda key, **kw: f"n/a ({why})" if why else fmt_figure(a.get(key), 100, "cm", **kw))
        text = (f"precision {spread('precision_m')}\n"
                f"accuracy {spread('accuracy_m', signed=True)}\n"
                f"correct (truth) {fmt_fraction(a.get('correct_fraction'))}\n"
                f"correct (blind) {fmt_fraction(a.get('correct_fraction_blind'))}\n"
                f"detected {fmt_fraction(a.get('detected_fraction'))}")
        box = ax.text(0.02, 0.97, text, transform=ax.transAxes, va="top", ha="left", fontsize=7.5,
                      family="monospace", bbox=dict(facecolor="white", alpha=0.85, edgecolor="0.7"))
        leg = ax.legend(fontsize=7, loc="upper right")
        ax.set_title(name)
        ax.set_xlabel("measured distance [m]")
        ax.set_ylabel(f"measurements per {w * 1000:.3g} mm")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        boxes.append((ax, top, [box, leg], truth if not lo <= truth <= hi else None))
    # Head room: the data's top stays below the text box and the legend (their
    # heights, in axes fractions, do not depend on the y-range), and an arrow
    # marks a truth outside the range in the band below them.
    fig.canvas.draw()
    for ax, top, artists, off_truth in boxes:
        frame = ax.get_window_extent()
        used = max(1 - (a.get_window_extent().y0 - frame.y0) / frame.height for a in artists)
        band = 0.09 if off_truth is not None else 0.0
        ax.set_ylim(0, top / max(0.2, 1 - used - band - 0.06))
        if off_truth is not None:
            lo, hi = ax.get_xlim()
            right = off_truth > hi
            y = 1 - used - 0.05
            ax.annotate(f"truth {off_truth:.4g} m, {abs(off_truth - (hi if right else lo)):.3g} m beyond this edge",
                        xy=(1.0 if right else 0.0, y), xycoords="axes fraction",
                        xytext=(-40 if right else 40, 0), textcoords="offset points",
                        ha="right" if right else "left", va="center", fontsize=8,
                        arrowprops=dict(arrowstyle="-|>", color="black", linewidth=1.4))
    return fig


def read_convergence(run, np):
    path = os.path.join(run.dir, "convergence.csv")
    need = ["shots", "runtime_s", "estimator", "value", "stderr"]
    _, rows, col = read_csv(path, need)
    series = {}
    for r, row in enumerate(rows):
        if col["estimator"] >= len(row):
            raise InputError(f"{path}: line {r + 2}: no estimator")
        series.setdefault(row[col["estimator"]], []).append(
            [cell(path, rows, r, col[n], n, empty_ok=n in ("value", "stderr")) for n in
             ("shots", "runtime_s", "value", "stderr")])
    return {n: np.array(p) for n, p in series.items()}


def convergence_figure(run, plt, np):
    series = read_convergence(run, np)
    colors = estimator_colors(list(series))
    # The figure convergence.csv follows, as summary.json records it (--figure).
    figure = str((run.summary.get("convergence") or {}).get("figure") or "figure")
    target = recorded_target(run.summary)
    # Every estimator gets its own line style and width (thinner on top), so
    # curves that coincide (centroid and mean_timestamp often do) all stay
    # visible; the legend names those within 2 % of an earlier one throughout.
    same_as = {}
    names = list(series)
    for i, n in enumerate(names):
        for m in names[:i]:
            a, b = series[n], series[m]
            if a.shape == b.shape and np.allclose(a[:, 2:], b[:, 2:], rtol=0.02, atol=0, equal_nan=True):
                same_as[n] = m
                break
    n_entries = len(series) + 1 + (target is not None)
    fig, axes, leg_ax = with_legend_row(plt, 2, 2, (6, 3.9), n_entries, 3)
    rel_all = []
    for k, (name, a) in enumerate(series.items()):
        shots, rt, val, se = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
        style, width = ESTIMATOR_STYLES[k % 4], 2.6 - 0.5 * (k % 4)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(val != 0, se / np.abs(val), np.nan)
        label = name + (f" (overlaps {same_as[name]})" if name in same_as else "")
        for col, x in enumerate((shots, rt)):
            ok = np.isfinite(val) & np.isfinite(se)
            ax = axes[0][col]
            ax.plot(x[ok], val[ok], color=colors[name], linestyle=style, linewidth=width, label=label)
            ax.fill_between(x[ok], (val - se)[ok], (val + se)[ok], color=colors[name], alpha=0.2,
                            linewidth=0)
            ax = axes[1][col]
            ok = np.isfinite(rel) & (rel > 0) & (x > 0)
            ax.plot(x[ok], rel[ok], color=colors[name], linestyle=style, linewidth=width,
                    label=f"{label}: relative stderr {rel[ok][-1]:.3g} at the end" if ok.any()
                    else f"{label}: n/a (no relative stderr)")
            if ok.sum() >= 2:  # 1/sqrt(x) through the last point
                xr = np.array([x[ok][0], x[ok][-1]])
                ax.plot(xr, rel[ok][-1] * np.sqrt(x[ok][-1] / xr), color=colors[name],
                        linestyle=":", linewidth=1)
            rel_all.extend(rel[ok])
    for col, xl in enumerate(("shots", "run time [s]")):
        top, bottom = axes[0][col], axes[1][col]
        top.set_xscale("log")
        top.set_xlabel(xl)
        top.set_ylabel(f"{figure} +- stderr")
        bottom.set_xscale("log")
        bottom.set_yscale("log")
        bottom.set_xlabel(xl)
        bottom.set_ylabel(f"relative standard error of {figure}")
        bottom.grid(True, which="both", alpha=0.3)
        if target is not None:
            bottom.axhline(target, color="black", linewidth=1.6, linestyle=(0, (8, 3)),
                           label=f"target {target:g} (--target-rel-error)")
        ys = rel_all + ([target] if target is not None else [])
        if ys:
            bottom.set_ylim(min(ys) / 1.5, max(ys) * 1.5)
    bottom.plot([], [], color="0.3", linestyle=":", linewidth=1,
                label="dotted: 1/sqrt scaling through the last point")
    axes[0][0].set_title("convergence against shots")
    axes[0][1].set_title("convergence against run time")
    if target is None:
        axes[1][0].set_title("target not recorded in summary.json", fontsize=9)
    handles, labels = axes[1][1].get_legend_handles_labels()
    leg_ax.legend(handles, labels, loc="upper center", ncol=3, fontsize=8.5, frameon=False)
    return fig


def figures(d, plt, np):
    """(file name, builder) of every PNG for run directory d."""
    out = [("histogram.png", histogram_figure), ("measurements.png", measurements_figure)]
    if os.path.isfile(os.path.join(d, "convergence.csv")):
        out.append(("convergence.png", convergence_figure))
    return out


def array_figures(d, plt, np):
    """An array run (docs/arrays.md): depth_map.png (measured, true, error) and
    intensity_map.png from pixels.csv, each with its colour bar; pixels that
    detected nothing are grey."""
    with open(os.path.join(d, "summary.json")) as f:
        summary = json.load(f)
    rows, cols = summary["array"]["rows"], summary["array"]["columns"]
    est = summary["frame"]["estimator"]
    _, data, idx = read_csv(os.path.join(d, "pixels.csv"),
                            ["row", "col", "range_m", "counts", est + "_distance_m"])
    shape = (rows, cols)
    measured, truth, counts = np.full(shape, np.nan), np.full(shape, np.nan), np.zeros(shape)
    for r in data:
        i, j = int(r[idx["row"]]), int(r[idx["col"]])
        truth[i, j] = float(r[idx["range_m"]])
        counts[i, j] = float(r[idx["counts"]])
        if r[idx[est + "_distance_m"]]:
            measured[i, j] = float(r[idx[est + "_distance_m"]])
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("0.7")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), layout="constrained")
    # One scale for both, wide enough for most measured ranges (outliers saturate).
    found = measured[np.isfinite(measured)]
    lo, hi = np.nanmin(truth), np.nanmax(truth)
    if found.size:
        lo, hi = min(lo, np.percentile(found, 5)), max(hi, np.percentile(found, 95))
    for ax, img, title in ((axes[0], measured, f"measured range ({est})"), (axes[1], truth, "true range")):
        im = ax.imshow(np.ma.masked_invalid(img), cmap=cmap, vmin=lo, vmax=hi)
        fig.colorbar(im, ax=ax, label="m")
        ax.set_title(title)
    err = measured - truth
    span = np.percentile(np.abs(err[np.isfinite(err)]), 95) if np.isfinite(err).any() else 1.0
    div = plt.get_cmap("RdBu_r").copy()
    div.set_bad("0.7")
    im = axes[2].imshow(np.ma.masked_invalid(err), cmap=div, vmin=-span, vmax=span)
    fig.colorbar(im, ax=axes[2], label="m")
    axes[2].set_title("measured - true (grey: none)")
    for ax in axes:
        ax.set_xlabel("column")
        ax.set_ylabel("row")
    fig2, ax = plt.subplots(figsize=(5.5, 4.4), layout="constrained")
    im = ax.imshow(counts, cmap="magma")
    fig2.colorbar(im, ax=ax, label="TDC codes (all shots)")
    ax.set_title("intensity")
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    return [("depth_map.png", fig), ("intensity_map.png", fig2)]


def spads_figures(d, plt, np):
    """A `dtofsim spads` directory: activity.png (the active fraction against
    time, seed Fig. 6) and first_detection.png (the first detection's density
    from the start state, the free-running SPAD and the exact stationary law,
    seed Fig. 8), each with its +-1 standard error band."""
    _, act, ia = read_csv(os.path.join(d, "activity.csv"),
                          ["lower_s", "upper_s", "active_fraction", "stderr",
                           "steady_active_fraction"])
    t = np.array([0.5 * (float(r[ia["lower_s"]]) + float(r[ia["upper_s"]])) for r in act]) * 1e9
    a = np.array([float(r[ia["active_fraction"]]) for r in act])
    se = np.array([float(r[ia["stderr"]]) for r in act])
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.fill_between(t, a - se, a + se, color="C0", alpha=0.3, lw=0)
    ax.plot(t, a, color="C0", lw=1, label="active fraction")
    steady = float(act[0][ia["steady_active_fraction"]]) if act else 0.0
    ax.axhline(steady, color="k", ls="--", lw=1, label=f"steady state {steady:.3g}")
    ax.set_xlabel("time from the window start (ns)")
    ax.set_ylabel("fraction of SPADs active")
    ax.set_ylim(0, 1.02)
    ax.legend()
    cols = ["lower_s", "upper_s", "fraction", "stderr", "free_running_fraction",
            "free_running_stderr", "stationary_fraction"]
    _, fd, i = read_csv(os.path.join(d, "first_detection.csv"), cols)
    lo = np.array([float(r[i["lower_s"]]) for r in fd])
    hi = np.array([float(r[i["upper_s"]]) for r in fd])
    tf, w = 0.5 * (lo + hi) * 1e9, (hi - lo) * 1e9
    col = {c: np.array([float(r[i[c]]) for r in fd]) / w for c in cols[2:]}  # per ns
    fig2, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    for key, err, label, color in (("fraction", "stderr", "this start state", "C0"),
                                   ("free_running_fraction", "free_running_stderr",
                                    "free-running SPAD", "C1")):
        ax.fill_between(tf, col[key] - col[err], col[key] + col[err], color=color, alpha=0.3, lw=0)
        ax.plot(tf, col[key], color=color, lw=1, label=label)
    ax.plot(tf, col["stationary_fraction"], "k--", lw=1, label="exact stationary")
    ax.set_xlabel("first detection after the window start (ns)")
    ax.set_ylabel("probability per ns")
    ax.legend()
    return [("activity.png", fig), ("first_detection.png", fig2)]


def main(argv):
    if len(argv) != 2 or argv[1] in ("-h", "--help"):
        sys.stderr.write("usage: plot.py DIR   (a `dtofsim run --out DIR` directory)\n")
        return 2
    d = argv[1]
    if os.path.isfile(os.path.join(d, "pixels.csv")):  # an array run
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
            import numpy as np
            written = []
            for name, fig in array_figures(d, plt, np):
                save(fig, os.path.join(d, name))
                plt.close(fig)
                written.append(name)
        except ImportError as e:
            sys.stderr.write(f"plot: {sys.executable} cannot import {e.name}: install python3-matplotlib\n")
            return 2
        except (InputError, OSError, json.JSONDecodeError, ValueError, KeyError) as e:
            sys.stderr.write(f"plot: error: {d}: {e}\n")
            return 2
        print("wrote " + ", ".join(os.path.join(d, w) for w in written))
        return 0
    if os.path.isfile(os.path.join(d, "activity.csv")):  # a `dtofsim spads` directory
        return write_figures(d, "spads", lambda plt, np: spads_figures(d, plt, np))
    missing = [f for f in ("summary.json", "histogram.csv", "measurements.csv")
               if not os.path.isfile(os.path.join(d, f))]
    if missing:
        sys.stderr.write(f"plot: {d} lacks {', '.join(missing)} (write it with `dtofsim run SCENE --out {d}`)\n")
        return 2

    def run_figures(plt, np):
        run = Run(d)
        for name, build in figures(d, plt, np):
            yield name, build(run, plt, np)

    return write_figures(d, "run", run_figures)


def write_figures(d, what, figures):
    """Saves into d every (file name, figure) that figures(plt, np) yields and
    says which; 2 (with the message) on bad input or without matplotlib.
    `what` names the directory's kind in messages ("run", "sweep")."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError as e:
        sys.stderr.write(f"plot: {sys.executable} cannot import {e.name}: install the Debian package "
                         "python3-matplotlib (apt-get install python3-matplotlib)\n")
        return 2
    written = []
    try:
        for name, fig in figures(plt, np):
            save(fig, os.path.join(d, name))
            plt.close(fig)
            written.append(name)
    except (InputError, json.JSONDecodeError) as e:
        sys.stderr.write(f"plot: error: {e}\n")
        return 2
    except (ValueError, TypeError, KeyError, IndexError) as e:  # a field of unexpected type
        sys.stderr.write(f"plot: error: {d}: unexpected content in the {what}'s files: {e!r}\n")
        return 2
    print("wrote " + ", ".join(os.path.join(d, w) for w in written))
    return 0

if __name__ == "__main__":
    sys.exit(main(sys.argv))
