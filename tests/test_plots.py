#!/usr/bin/env python3
"""Checks of scripts/plot.py's figures through matplotlib (run by ctest):
usage: test_plots.py DTOFSIM_EXE SOURCE_DIR

Small runs of the seed scenes through the dtofsim executable, then the
properties that can be checked mechanically: plotting exits 0 on every run
(an empty histogram and a single measurement included); no legend or text box
lies on data; one bin width for all estimators; every distance inside the
shown range and the truth either inside it or marked by an arrow; "no counts"
on an empty histogram; "n/a (reason)" for a figure that summary.json reports
as null; histogram.csv columns read by name (lower_s/upper_s place the bars);
convergence.png marks the recorded target and draws every estimator; the blind
window drawn where summary.json's readout.*.blind_window puts it; bad input
gives exit 2 naming the file. Exit 77 (skipped) without matplotlib unless $CI.
"""

import contextlib
import csv
import io
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

EXE, SRC = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.join(SRC, "scripts"))
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.legend import Legend
    from matplotlib.patches import Rectangle
except ImportError as e:
    print(f"{sys.executable} cannot import {e.name} (Debian: python3-matplotlib)")
    sys.exit(1 if os.environ.get("CI") else 77)
import plot  # noqa: E402  (scripts/plot.py)

TMP = tempfile.mkdtemp(prefix="dtofsim_plots_")
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def run(tag, scene, *args):
    d = os.path.join(TMP, tag)
    r = subprocess.run([EXE, "run", os.path.join(SRC, "stimuli", scene), "--out", d, *args],
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"dtofsim run {scene} {' '.join(args)} failed ({r.returncode}): {r.stderr}")
    return d


def sets(*kv):
    return [a for x in kv for a in ("--set", x)]


def plot_dir(d):
    """plot.main on d: (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = plot.main(["plot.py", d])
    return rc, err.getvalue()


def build(d, builder):
    fig = builder(plot.Run(d), plt, np)
    fig.canvas.draw()
    return fig


def texts(fig):
    return [t.get_text() for t in fig.findobj(matplotlib.text.Text)]


def data_axes(fig):
    return [ax for ax in fig.axes if ax.axison and ax.get_visible()]


def overlaps(a, b):
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def bars(ax):
    return [p for p in ax.patches if isinstance(p, Rectangle) and p.get_height() > 0]


def csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


fig15 = run("fig15", "tontini2020_fig15.toml", *sets("acquisition.shots=2000"))
table1 = run("table1", "tontini2020_table1.toml", *sets("acquisition.shots=500", "acquisition.measurements=40"))
empty = run("empty", "tontini2020_table1.toml",
            *sets("target.reflectivity=0", "background.irradiance=0 W/m^2", "pixel.dcr=0 Hz",
                  "acquisition.shots=100", "acquisition.measurements=3"))
one = run("one", "tontini2020_table1.toml", *sets("acquisition.shots=500", "acquisition.measurements=1"))
conv = run("conv", "tontini2020_table1.toml",
           *sets("acquisition.shots=200", "acquisition.measurements=40"), "--target-rel-error", "1e-9")

for d in (fig15, table1, empty, one, conv):
    rc, err = plot_dir(d)
    names = ["histogram.png", "measurements.png"] + (["convergence.png"] if d == conv else [])
    check(rc == 0 and all(os.path.getsize(os.path.join(d, n)) > 10000 for n in names),
          f"plot exits 0 and writes {', '.join(names)} for {os.path.basename(d)} {err.strip()}")
    check(not [f for f in os.listdir(d) if "partial" in f], f"no partial files left in {d}")

# Histogram: legends lie outside every data axes (fig14/15 log panel, Table 1).
for d in (fig15, table1):
    fig = build(d, plot.histogram_figure)
    legends = fig.findobj(Legend)
    check(len(legends) == 1, f"{os.path.basename(d)} histogram has one legend")
    check(all(not overlaps(leg.get_window_extent(), ax.get_window_extent())
              for leg in legends for ax in data_axes(fig)),
          f"{os.path.basename(d)} histogram legend lies outside the data axes")
    plt.close(fig)

# Measurements: one bin width, data inside the range, truth inside or arrowed,
# legend and text box above the tallest bar.
for d in (fig15, table1):
    tag = os.path.basename(d)
    fig = build(d, plot.measurements_figure)
    run_ = plot.Run(d)
    rows = csv_rows(os.path.join(d, "measurements.csv"))
    widths = {round(p.get_width(), 12) for ax in data_axes(fig) for p in bars(ax)}
    check(len(widths) == 1, f"{tag} measurements: one bin width for all estimators ({widths})")
    for ax in data_axes(fig):
        name = ax.get_title()
        lo, hi = ax.get_xlim()
        dist = [float(r[name + "_m"]) for r in rows if r[name + "_m"]]
        check(dist and lo <= min(dist) and max(dist) <= hi, f"{tag} {name}: every distance shown")
        check(hi - lo < 60 * (max(dist) - min(dist) + list(widths)[0]),
              f"{tag} {name}: the range is not mostly empty")
        inside = lo <= run_.truth_m <= hi
        arrows = [t for t in ax.texts if t.get_text().startswith("truth") and t.arrow_patch]
        check(inside != bool(arrows), f"{tag} {name}: truth inside the range or marked by an arrow")
        top = max(p.get_window_extent().y1 for p in bars(ax))
        boxes = [ax.get_legend()] + [t for t in ax.texts if t.get_bbox_patch()]
        check(all(b.get_window_extent().y0 > top for b in boxes),
              f"{tag} {name}: legend and text box above the tallest bar")
    plt.close(fig)

# The blind window: drawn at summary.json's readout.*.blind_window, and moved
# with it (the plot reads the window, it does not recompute it); none without
# a centroid.
def blind_edges(fig):
    """Per panel title, the x of the blind window's two edge lines."""
    out = {}
    for ax in data_axes(fig):
        lines = [ln for ln in ax.get_lines() if ln.get_color() == "tab:orange" and ln.get_linestyle() == "--"]
        out[ax.get_title()] = sorted(float(ln.get_xdata()[0]) for ln in lines)
    return out


def windows(d):
    with open(os.path.join(d, "summary.json")) as f:
        return {n: a["blind_window"] for n, a in json.load(f)["readout"].items()}


for d, shift in ((table1, 0.0), (os.path.join(TMP, "table1_shifted"), 0.0123)):
    if shift:
        shutil.copytree(table1, d)
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
        for a in s["readout"].values():
            a["blind_window"]["centroid_m"] += shift
        with open(os.path.join(d, "summary.json"), "w") as f:
            json.dump(s, f)
    fig = build(d, plot.measurements_figure)
    edges, want = blind_edges(fig), windows(d)
    check(set(edges) == set(want) and all(
        np.allclose(edges[n], [w["centroid_m"] - w["half_width_m"], w["centroid_m"] + w["half_width_m"]],
                    rtol=0, atol=1e-12) for n, w in want.items()),
        f"{os.path.basename(d)}: the blind window is drawn at summary.json's blind_window {edges}")
    plt.close(fig)
check(all(w["centroid_m"] is None for w in windows(empty).values()), "no detection: no blind centroid")
fig = build(empty, plot.measurements_figure)
check(not any(blind_edges(fig).values()), "no detection: no blind window drawn")
plt.close(fig)

# Empty histogram.
fig = build(empty, plot.histogram_figure)
check(texts(fig).count("no counts") == 2, "empty run: 'no counts' on both histogram panels")
plt.close(fig)

# A figure reported as null; histogram.csv with bin edges after code,count.
null = os.path.join(TMP, "one_null")
shutil.copytree(one, null)
with open(os.path.join(null, "summary.json")) as f:
    s = json.load(f)
for a in s["readout"].values():
    a["precision_m"] = {"value": None, "stderr": None, "reason": "needs at least 2 measurements"}
with open(os.path.join(null, "summary.json"), "w") as f:
    json.dump(s, f)
lsb = plot.Run(null).lsb
rows = csv_rows(os.path.join(one, "histogram.csv"))
lower = np.concatenate([[0], np.cumsum([(1.1 if int(r["code"]) % 2 == 0 else 0.9) * lsb for r in rows])])
with open(os.path.join(null, "histogram.csv"), "w") as f:
    f.write("code,count,lower_s,upper_s\n")
    for i, r in enumerate(rows):
        f.write(f"{r['code']},{r['count']},{lower[i]!r},{lower[i + 1]!r}\n")
check(plot_dir(null)[0] == 0, "plot exits 0 with null figures and lower_s/upper_s columns")
fig = build(null, plot.measurements_figure)
check(sum("precision n/a (needs at least 2 measurements)" in t for t in texts(fig)) == len(s["readout"]),
      "a null precision is shown as 'n/a (reason)' in every panel")
plt.close(fig)
fig = build(null, plot.histogram_figure)
lefts = sorted(p.get_x() for p in bars(fig.axes[0]))
want = sorted(lower[i] * 1e9 for i, r in enumerate(rows) if float(r["count"]) > 0)
check(len(lefts) == len(want) and np.allclose(lefts, want), "the bars sit at histogram.csv's lower_s")
plt.close(fig)

# Convergence: the recorded target marked and in range, every estimator drawn.
check(plot.recorded_target({"convergence": {"target_rel_error": 0.05, "figure": "precision_m"}}) == 0.05,
      "the target is read from summary.json's convergence")
check(plot.recorded_target({"shots": 3}) is None, "no target when none is recorded")
marked = os.path.join(TMP, "conv_target")
shutil.copytree(conv, marked)
with open(os.path.join(marked, "summary.json")) as f:
    s = json.load(f)
s["convergence"] = {"target_rel_error": 0.05, "figure": "precision_m"}
with open(os.path.join(marked, "summary.json"), "w") as f:
    json.dump(s, f)
fig = build(marked, plot.convergence_figure)
names = {r["estimator"] for r in csv_rows(os.path.join(conv, "convergence.csv"))}
bottom = [ax for ax in data_axes(fig) if ax.get_yscale() == "log"]
check(len(bottom) == 2, "two relative-error panels")
for ax in bottom:
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("target 0.05")]
    lo, hi = ax.get_ylim()
    check(len(lines) == 1 and list(lines[0].get_ydata()) == [0.05, 0.05] and lo < 0.05 < hi,
          "the target is a line inside the relative-error panel's range")
    for n in names:
        drawn = [ln for ln in ax.get_lines() if ln.get_label().startswith(n) and len(ln.get_xdata()) > 0]
        check(len(drawn) == 1, f"estimator {n} drawn in the relative-error panel")
    styles = {(ln.get_linestyle(), ln.get_linewidth()) for ln in ax.get_lines()
              if any(ln.get_label().startswith(n) for n in names)}
    check(len(styles) == len(names), "each estimator has its own line style and width")
check(all(not overlaps(leg.get_window_extent(), ax.get_window_extent())
          for leg in fig.findobj(Legend) for ax in data_axes(fig)), "convergence legend outside the data axes")
plt.close(fig)

# Bad input: exit 2 naming the file and the column.
bad = os.path.join(TMP, "bad")
shutil.copytree(one, bad)
with open(os.path.join(bad, "histogram.csv"), "w") as f:
    f.write("code,counts\n0,1\n")
rc, err = plot_dir(bad)
check(rc == 2 and "histogram.csv" in err and "count" in err and len(err.strip().splitlines()) == 1,
      f"a histogram.csv without 'count': exit 2, one line naming file and column ({err.strip()})")
with open(os.path.join(bad, "histogram.csv"), "w") as f:
    f.write("code,count\n0,1\n1,x\n")
rc, err = plot_dir(bad)
check(rc == 2 and "line 3" in err and "count" in err, f"a bad count: exit 2 naming line and column ({err.strip()})")

# An array run: its depth and intensity maps, each with a colour bar; a
# pixels.csv without the depth estimator's column is exit 2 naming it.
arr = run("array", "array_plane.toml", *sets("array.rows=4", "array.columns=5", "acquisition.shots=50"))
rc, err = plot_dir(arr)
check(rc == 0 and all(os.path.isfile(os.path.join(arr, f)) for f in ("depth_map.png", "intensity_map.png")),
      f"array: depth_map.png and intensity_map.png ({err.strip()})")
figs = plot.array_figures(arr, plt, np)
check(len(figs[0][1].axes) == 6 and len(figs[1][1].axes) == 2,
      "array: three depth panels and the intensity, each with its colour bar")
check(figs[0][1].axes[1].images[0].get_array().shape == (4, 5), "array: the maps are rows x columns")
for _, f in figs:
    plt.close(f)
with open(os.path.join(arr, "pixels.csv"), "w") as f:
    f.write("row,col,range_m,counts\n0,0,1.9,3\n")
rc, err = plot_dir(arr)
check(rc == 2 and "pixels.csv" in err and "matched_filter_distance_m" in err,
      f"array: a pixels.csv without the estimator's column: exit 2 naming it ({err.strip()})")
# scripts/plot_sweep.py on a distance x coincidence-N sweep, through `dtofsim plot`.
import plot_sweep  # noqa: E402

sw_dir = os.path.join(TMP, "sweep")
r = subprocess.run([EXE, "sweep", os.path.join(SRC, "stimuli", "tontini2020_fig15.toml"), "--out", sw_dir,
                    "--quiet", "--sweep", "target.distance=0.3:1.9:3 m", "--sweep", "coincidence.photons=1,2,3",
                    *sets("acquisition.shots=300", "acquisition.measurements=4")],
                   capture_output=True, text=True)
check(r.returncode == 0, f"a tiny sweep runs ({r.stderr.strip()[-200:]})")
r = subprocess.run([EXE, "plot", sw_dir], capture_output=True, text=True)
pngs = sorted(f for f in os.listdir(sw_dir) if f.endswith(".png"))
check(r.returncode == 0 and pngs == ["sweep_detected_fraction.png", "sweep_distance_m.png", "sweep_precision_m.png"],
      f"dtofsim plot on a sweep writes the default figures ({pngs}, {r.stderr.strip()})")
sw = plot_sweep.Sweep(sw_dir)
estimators = sorted({c.split(".")[0] for c in sw.columns if c.endswith(".precision_m")})
for figure, panels in (("precision_m", len(estimators)), ("detected_fraction", 1), ("peak.distance_m", 1)):
    fig = plot_sweep.sweep_figure(sw, figure, plt)
    fig.canvas.draw()
    axes = data_axes(fig)
    check(len(axes) == panels, f"{figure}: {panels} panel(s)")
    for ax in axes:
        check(ax.get_xlabel() == "target.distance [m]", f"{figure}: x is target.distance in m")
        check(len(ax.containers) == 3, f"{figure} {ax.get_title()}: one line per coincidence.photons value")
        xs = [list(c.lines[0].get_xdata()) for c in ax.containers]
        check(all(x in ([0.3, 1.1, 1.9], []) for x in xs), f"{figure}: x at the swept SI values ({xs})")
    names = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    check(any(n.startswith("coincidence.photons = 1") for n in names)
          and any(n.startswith("coincidence.photons = 3") for n in names), f"{figure}: the legend names the lines")
    check(all(not overlaps(lg.get_window_extent(), ax.get_window_extent())
              for lg in fig.legends for ax in axes), f"{figure}: the legend outside the data axes")
    plt.close(fig)
# N = 3 cannot fire in 2.3 ns: its line has no values and says so; the others have error bars.
fig = plot_sweep.sweep_figure(sw, "detected_fraction", plt)
names = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
check("coincidence.photons = 3" in names and "coincidence.photons = 1" in names,
      f"detected_fraction: the shots' fraction is 0 at N = 3, still a value ({names})")
ax = data_axes(fig)[0]
check(any(c.has_yerr and len(c.lines[0].get_xdata()) == 3 for c in ax.containers), "error bars from the stderr column")
plt.close(fig)
fig = plot_sweep.sweep_figure(sw, "precision_m", plt)
names = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
check("coincidence.photons = 3 (no value)" in names, f"a line without values says so ({names})")
plt.close(fig)
# Bad input: exit 2 naming the file.
os.remove(os.path.join(sw_dir, "sweep.csv"))
r = subprocess.run([EXE, "plot", sw_dir], capture_output=True, text=True)
check(r.returncode == 2 and "sweep.csv" in r.stderr, f"a sweep without sweep.csv: exit 2 naming it ({r.stderr.strip()})")
rc = plot_sweep.main(["plot_sweep.py", sw_dir])
check(rc == 2, "plot_sweep.py itself: exit 2 without sweep.csv")

if not os.environ.get("DTOFSIM_KEEP_TEMP"):
    shutil.rmtree(TMP, ignore_errors=True)
else:
    print("kept", TMP)
print(f"{len(failures)} failed" if failures else "all passed")
sys.exit(1 if failures else 0)
