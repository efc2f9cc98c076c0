#!/usr/bin/env python3
"""Render the PNGs of a `dtofsim sweep` output directory (`dtofsim plot DIR`).

usage: plot_sweep.py DIR [FIGURE ...]

Reads DIR/sweep.json and DIR/sweep.csv and writes, per FIGURE (default: the
sweep's --plot list as sweep.json records it, else distance_m, precision_m,
detected_fraction),

  DIR/sweep_FIGURE.png  FIGURE against the first swept key (its SI value, on a
                        log axis for a log range; its values as labels when
                        they are not numbers), one line per value of the other
                        swept keys, error bars +- the stderr column where
                        sweep.csv has one; a point without a value is left out
                        (a line without any says "(no value)"); a distance
                        against target.distance also shows the truth

FIGURE names sweep.csv columns: a column itself (`detected_fraction`, the
shots' fraction; `peak.precision_m`: one estimator), or a readout figure
(`precision_m`): one panel per estimator. Legends sit outside the axes. Each
PNG is written to a temporary file and renamed (scripts/plot.py's save).
Exit codes: 0 success, 2 bad input or matplotlib missing (Debian:
python3-matplotlib), 1 internal error.
"""

import csv
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot import InputError, write_figures  # noqa: E402  (scripts/plot.py)

DEFAULT = ["distance_m", "precision_m", "detected_fraction"]
UNITS = {"_m": "m", "_s": "s", "_hz": "Hz"}


class Sweep:
    def __init__(self, d):
        self.dir = d
        with open(os.path.join(d, "sweep.json")) as f:
            self.spec = json.load(f)
        try:
            self.grid = self.spec["grid"]
            self.keys = [a["key"] for a in self.grid]
        except (KeyError, TypeError) as e:
            raise InputError(f"{d}/sweep.json: missing or bad key {e}") from e
        if not self.keys:
            raise InputError(f"{d}/sweep.json: no swept key")
        path = os.path.join(d, "sweep.csv")
        with open(path, newline="") as f:
            self.rows = list(csv.DictReader(f))
        self.columns = list(self.rows[0].keys()) if self.rows else []
        missing = [c for k in self.keys for c in (k, k + "_si") if c not in self.columns]
        if not self.rows or missing:
            raise InputError(f"{path}: no rows" if not self.rows else
                             f"{path}: header lacks the column {', '.join(missing)}")
        self.path = path

    def number(self, row, column, r):
        """A cell as a float; None when empty (no value, or no stderr)."""
        text = row.get(column, "")
        if text == "":
            return None
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"{self.path}: line {r + 2}, column {column}: '{text}' is not a number") from None
        return v if math.isfinite(v) else None

    def panels(self, figure):
        """The columns FIGURE names: itself, or ESTIMATOR.FIGURE for each estimator."""
        if figure in self.columns:
            return [figure]
        cols = [c for c in self.columns if c.endswith("." + figure) and not c.endswith("_stderr")]
        if not cols:
            raise InputError(f"{self.path}: no column {figure} or ESTIMATOR.{figure}")
        return cols


def unit_of(column):
    for suffix, unit in UNITS.items():
        if column.endswith(suffix):
            return unit
    return ""


def sweep_figure(sw, figure, plt):
    """FIGURE against the first swept key, one line per value of the others."""
    first = sw.grid[0]
    xs_si = [sw.number(row, first["key"] + "_si", r) for r, row in enumerate(sw.rows)]
    numeric = all(x is not None for x in xs_si)
    labels = list(dict.fromkeys(row[first["key"]] for row in sw.rows))  # in grid order
    others = sw.keys[1:]
    groups = {}  # the other keys' values -> rows, in grid order
    for r, row in enumerate(sw.rows):
        groups.setdefault(tuple(row[k] for k in others), []).append(r)
    cols = sw.panels(figure)
    fig, axes = plt.subplots(1, len(cols), figsize=(4.2 * len(cols) + 2.2, 4.2), squeeze=False, sharey=True)
    for ax, col in zip(axes[0], cols):
        for i, (values, rows) in enumerate(groups.items()):
            x, y, e = [], [], []
            for r in rows:
                v = sw.number(sw.rows[r], col, r)
                if v is None:
                    continue
                x.append(xs_si[r] if numeric else labels.index(sw.rows[r][first["key"]]))
                y.append(v)
                se = sw.number(sw.rows[r], col + "_stderr", r)
                e.append(se if se is not None else 0.0)
            label = ", ".join(f"{k} = {v}" for k, v in zip(others, values)) or col
            if not x:
                label += " (no value)"
            ax.errorbar(x, y, yerr=e, marker="o", ms=4, capsize=3, lw=1.2, label=label)
        if numeric and first["key"] == "target.distance" and figure.endswith("distance_m"):
            ax.plot([min(xs_si), max(xs_si)], [min(xs_si), max(xs_si)], "k:", lw=1, label="truth")
        if numeric and first.get("log"):
            ax.set_xscale("log")
        if not numeric:
            ax.set_xticks(range(len(labels)))
            ax.set_xticklabels(labels)
            ax.set_xlim(-0.5, len(labels) - 0.5)
        unit = first.get("si_unit", "") if numeric else ""
        ax.set_xlabel(first["key"] + (f" [{unit}]" if unit else ""))
        ax.set_title(col, fontsize=10)
        ax.grid(True, alpha=0.3)
    u = unit_of(figure)
    axes[0][0].set_ylabel(figure + (f" [{u}]" if u else ""))
    handles, names = axes[0][0].get_legend_handles_labels()
    if len(handles) > 1:
        fig.legend(handles, names, loc="center left", bbox_to_anchor=(1.0 - 2.1 / fig.get_figwidth(), 0.5),
                   fontsize=8, frameon=False)
    fig.suptitle(f"{figure} against {first['key']} ({os.path.basename(os.path.abspath(sw.dir))})")
    fig.tight_layout(rect=(0, 0, 1.0 - 2.2 / fig.get_figwidth(), 0.95))
    return fig


def main(argv):
    if len(argv) < 2 or argv[1] in ("-h", "--help"):
        sys.stderr.write("usage: plot_sweep.py DIR [FIGURE ...]   (a `dtofsim sweep --out DIR` directory)\n")
        return 2
    d = argv[1]
    missing = [f for f in ("sweep.json", "sweep.csv") if not os.path.isfile(os.path.join(d, f))]
    if missing:
        sys.stderr.write(f"plot: {d} lacks {', '.join(missing)} (write it with `dtofsim sweep SCENE --sweep SPEC "
                         f"--out {d}`)\n")
        return 2

    def sweep_figures(plt, np):
        sw = Sweep(d)
        for figure in argv[2:] or sw.spec.get("plots") or DEFAULT:
            yield f"sweep_{figure}.png", sweep_figure(sw, figure, plt)

    return write_figures(d, "sweep", sweep_figures)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
