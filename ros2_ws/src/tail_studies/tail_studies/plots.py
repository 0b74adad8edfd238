"""Plots of a study's result table: basin maps, gain maps with the actuator-authority boundary, coverage.

ROS-free (matplotlib, Agg). Each function takes the table of
:func:`~tail_studies.runner.read_results` and writes one PNG.

* :func:`plot_basin_map`: the design's two initial-strain axes, each point coloured by its
  ``attractor_class`` (the census's classes), with the class fractions and mean amplitudes in the legend.
* :func:`plot_gain_map`: two numeric axes (e.g. ``gain`` on a log axis and ``amplitude_g``), panels of
  the suppression (closed / open-loop amplitude, %) of each tail and the peak voltage of each tail, with
  the contour where the peak voltage reaches the actuator's limit (``run.voltage_limit_v``): beyond it
  the law as computed (unclipped) asks more than the PZTs give, and the rig saturates.
* :func:`plot_coverage`: per parameter and plant, the fraction of seeds whose 95 % interval contains
  the true value with its Wilson 95 % interval, against the nominal 0.95.
"""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["plot_basin_map", "plot_gain_map", "plot_coverage", "LOG_AXES"]

#: Axes drawn on a log scale when their values span more than a decade.
LOG_AXES = ("gain",)
_LABELS = {"right_strain_ue": "right tail initial strain u1(0) (ue)",
           "left_strain_ue": "left tail initial strain u2(0) (ue)",
           "gain": "control gain G (model units)", "amplitude_g": "excitation amplitude F (g)",
           "frequency_hz": "excitation frequency (Hz)"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(table, x: str, y: str, column: str):
    """(x values, y values, Z (ny, nx)) of a grid design's column."""
    xs, ys = np.unique(table[x].to_numpy(float)), np.unique(table[y].to_numpy(float))
    z = np.full((len(ys), len(xs)), np.nan, dtype=object if table[column].dtype == object else float)
    ix = np.searchsorted(xs, table[x].to_numpy(float))
    iy = np.searchsorted(ys, table[y].to_numpy(float))
    z[iy, ix] = table[column].to_numpy()
    return xs, ys, z


def plot_basin_map(table, path, title: str = "", x: str = "right_strain_ue", y: str = "left_strain_ue"):
    """Basin-of-attraction map: every point of the (x, y) grid coloured by its attractor class."""
    plt = _plt()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    classes = list(table["attractor_class"].value_counts().index)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    cmap = ListedColormap([colors[i % len(colors)] for i in range(len(classes))])
    index = table["attractor_class"].map({c: i for i, c in enumerate(classes)}).astype(float)
    xs, ys, z = _grid(table.assign(_class=index), x, y, "_class")
    fig, ax = plt.subplots(figsize=(7.5, 6.0))
    ax.pcolormesh(xs, ys, z.astype(float), cmap=cmap, shading="nearest", vmin=-0.5, vmax=len(classes) - 0.5)
    handles = []
    for i, c in enumerate(classes):
        rows = table[table["attractor_class"] == c]
        amps = "" if c in ("escaped", "unsettled") else \
            f" ({rows['right_amplitude_ue'].mean():.0f}, {rows['left_amplitude_ue'].mean():.0f} ue)"
        handles.append(Patch(color=cmap(i), label=f"{c}{amps}: {100 * len(rows) / len(table):.1f} %"))
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    ax.set_title(title or f"basins of attraction ({len(table)} initial conditions)", fontsize=9)
    ax.set_xlabel(_LABELS.get(x, x))
    ax.set_ylabel(_LABELS.get(y, y))
    fig.tight_layout()
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_gain_map(table, path, x: str, y: str, voltage_limit_v: float, title: str = ""):
    """Suppression (%) and peak voltage (V) of both tails over the (x, y) grid, with the authority boundary."""
    plt = _plt()
    from matplotlib.colors import LogNorm

    panels = [(f"{t}_suppression", f"{t} tail: closed / open-loop amplitude (%)", 100.0) for t in ("right", "left")
              if f"{t}_suppression" in table] + \
             [(f"{t}_peak_voltage_v", f"{t} tail: steady peak voltage (V)", 1.0) for t in ("right", "left")
              if f"{t}_peak_voltage_v" in table]
    fig, axes = plt.subplots(2, max(1, (len(panels) + 1) // 2), figsize=(12.0, 9.0), squeeze=False)
    axes = axes.T.ravel()
    peak = None
    if "right_peak_voltage_v" in table and "left_peak_voltage_v" in table:
        peak = table.assign(_peak=np.maximum(table["right_peak_voltage_v"], table["left_peak_voltage_v"]))
    for ax, (column, label, scale) in zip(axes, panels):
        xs, ys, z = _grid(table, x, y, column)
        z = z.astype(float) * scale
        positive = z[np.isfinite(z) & (z > 0)]
        norm = LogNorm(vmin=positive.min(), vmax=positive.max()) if positive.size and \
            positive.max() / positive.min() > 30 else None
        mesh = ax.pcolormesh(xs, ys, z, shading="nearest", norm=norm, cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=label)
        if peak is not None:
            _, _, zp = _grid(peak, x, y, "_peak")
            zp = zp.astype(float)
            if np.nanmin(zp) < voltage_limit_v < np.nanmax(zp):
                cs = ax.contour(xs, ys, zp, levels=[voltage_limit_v], colors="red", linewidths=1.8)
                ax.clabel(cs, fmt="%g V limit", fontsize=7, inline=False)
        for name, setter in ((x, ax.set_xscale), (y, ax.set_yscale)):
            values = table[name].to_numpy(float)
            if name in LOG_AXES and values.min() > 0 and values.max() / values.min() > 10:
                setter("log")
        ax.set_xlabel(_LABELS.get(x, x))
        ax.set_ylabel(_LABELS.get(y, y))
        ax.set_title(label, fontsize=9)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(title + f"\nred: the larger tail's peak voltage reaches {voltage_limit_v:g} V (actuator authority); "
                         "beyond it the PZTs saturate", fontsize=9)
    fig.tight_layout()
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_coverage(coverage, path, title: str = "", nominal: float = 0.95):
    """Coverage per parameter (rows of :func:`~tail_studies.summary.coverage_table`)."""
    plt = _plt()
    parameters = list(dict.fromkeys(coverage["parameter"]))
    plants = list(dict.fromkeys(coverage["plant"])) if "plant" in coverage else [None]
    fig, ax = plt.subplots(figsize=(9.0, 5.5))
    width = 0.8 / len(plants)
    for j, plant in enumerate(plants):
        rows = coverage if plant is None else coverage[coverage["plant"] == plant]
        rows = rows.set_index("parameter").reindex(parameters)
        pos = np.arange(len(parameters)) + (j - (len(plants) - 1) / 2) * width
        err = np.vstack([rows["coverage"] - rows["wilson_low"], rows["wilson_high"] - rows["coverage"]])
        n = int(rows["n"].min())
        ax.errorbar(pos, rows["coverage"], yerr=err, fmt="o", capsize=3,
                    label=f"{plant or 'study'} (n = {n} seeds)")
    ax.axhline(nominal, color="k", linestyle="--", linewidth=1, label=f"nominal {nominal:.0%}")
    ax.set_xticks(np.arange(len(parameters)))
    ax.set_xticklabels(parameters, rotation=40, ha="right", fontsize=7)
    ax.set_ylabel("fraction of seeds whose 95 % interval holds the true value")
    ax.set_ylim(min(0.5, float(coverage["wilson_low"].min()) - 0.05), 1.01)
    ax.legend(fontsize=8)
    ax.set_title(title or "identification interval coverage (error bars: Wilson 95 %)", fontsize=9)
    fig.tight_layout()
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
