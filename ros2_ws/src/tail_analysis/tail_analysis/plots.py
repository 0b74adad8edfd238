"""Response-curve plots in the dissertation's style: stable solid, unstable dashed, bifurcations marked.

One panel per oscillator (right tail, left tail, then their absorbers), amplitude
against the continued parameter; several diagrams (the curves (a), (b), ... of a
figure, e.g. increasing gains) share the panels in different colours. Simulation
results (census attractors, up/down sweeps) can be drawn over the curves
(:func:`plot_overlay`).
"""

from __future__ import annotations

import pathlib
from typing import Sequence

import numpy as np

from .continuation import Diagram

__all__ = ["PARAMETER_AXIS", "plot_diagrams", "plot_overlay", "plot_basin_map"]

PARAMETER_AXIS = {"frequency_hz": "excitation frequency (Hz)", "amplitude_g": "excitation amplitude F (g)",
                  "gain": "control gain G"}
ROMAN = ("i", "ii", "iii", "iv", "v", "vi", "vii", "viii")
MARKERS = {"fold": ("o", "saddle-node"), "branch_point": ("s", "pitchfork"),
           "hopf": ("*", "Hopf (ODE: Neimark-Sacker)")}


def _figure(n_panels: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(n_panels, 2)
    rows = (n_panels + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 4.2 * rows), squeeze=False)
    return plt, fig, axes.ravel()


def _draw(ax, diagram: Diagram, column: int, color, label: str | None, width: float = 1.0, alpha: float = 1.0) -> None:
    for branch in diagram.branches:
        lam, amp, stable = branch.parameter, branch.amplitudes_ue[:, column], branch.stable
        # Split into runs of equal stability; neighbouring runs share their end point.
        edges = np.flatnonzero(np.diff(stable.astype(int))) + 1
        starts = np.concatenate([[0], edges])
        stops = np.concatenate([edges, [len(lam)]])
        for a, b in zip(starts, stops):
            seg = slice(max(a - 1, 0), b)
            ax.plot(lam[seg], amp[seg], color=color, linestyle="-" if stable[a] else "--",
                    linewidth=width * (1.6 if stable[a] else 1.0), alpha=alpha, label=label)
            label = None
        for sp in branch.special:
            if sp.kind in MARKERS:
                ax.plot(sp.parameter, sp.amplitudes_ue[column], MARKERS[sp.kind][0], color=color, alpha=alpha,
                        markerfacecolor="none" if sp.criticality == "subcritical" else color, markersize=6)


def plot_diagrams(diagrams: Sequence[Diagram], labels: Sequence[str], path: str | pathlib.Path,
                  title: str = "", overlay=None, ode: Sequence[Diagram] | None = None, sweeps=None,
                  note: str = "", modulated: Sequence[Sequence] | None = None) -> pathlib.Path:
    """Draw one or more diagrams of the same case and parameter to ``path`` (PNG).

    Legend: line styles (stable/unstable), markers (filled: saddle-node, supercritical
    pitchfork, Hopf; open square: subcritical pitchfork) and one colour per diagram.
    ``ode``: the full ODE's diagrams of the same curves (harmonic balance), drawn in the same colours with
    thick lines over the first-order ones (thin, translucent); ``sweeps``: a
    :class:`~tail_analysis.census.SweepResult` of the same curves (one sweep id per curve; triangles
    up/down); ``overlay``: a callable ``overlay(ax, column)`` drawing more on each panel; ``note``: a line
    under the title (e.g. the continuation window); ``modulated``: per curve, the families of modulated
    responses (:class:`~tail_analysis.modulated_responses.ModulatedBranch`) whose amplitude envelope
    (smallest and largest amplitude over the modulation) is drawn dotted.
    """
    if not diagrams:
        raise ValueError("nothing to plot: no diagram")
    names = diagrams[0].labels
    plt, fig, axes = _figure(len(names))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    thin = ode is not None
    for j, (d, lab) in enumerate(zip(diagrams, labels)):
        color = colors[j % len(colors)]
        for col, ax in enumerate(axes[: len(names)]):
            _draw(ax, d, col, color, lab if col == 0 else None, width=0.7 if thin else 1.0, alpha=0.45 if thin else 1.0)
            if ode is not None:
                _draw(ax, ode[j], col, color, None, width=1.4)
            for fam in (modulated[j] if modulated is not None else ()):
                for env in (fam.envelope_min_ue, fam.envelope_max_ue):
                    ax.plot(fam.parameter, env[:, col], ":", color=color, linewidth=1.2)
            if sweeps is not None:
                for direction, marker in (("up", "^"), ("down", "v")):
                    rows = (sweeps.sweep_id == j) & (sweeps.direction == direction) & ~sweeps.escaped
                    if col < sweeps.amplitudes_ue.shape[1]:
                        ax.plot(sweeps.parameter[rows], sweeps.amplitudes_ue[rows, col], marker, color=color,
                                markersize=3.5, linestyle="", markerfacecolor="none")
    unit = {n: ("ue" if not n.endswith("absorber") else "filter units") for n in names}
    for col, (ax, name) in enumerate(zip(axes, names)):
        if overlay is not None:
            overlay(ax, col)
        ax.set_xlabel(PARAMETER_AXIS[diagrams[0].parameter_name])
        ax.set_ylabel(f"{name.replace('_', ' ')} amplitude ({unit[name]})")
        ax.set_title(f"({ROMAN[col]}) {name.replace('_', ' ')}")
        ax.set_xlim(*diagrams[0].parameter_range)
        ax.set_ylim(bottom=0.0)
        ax.grid(True, alpha=0.3)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    handles, texts = axes[0].get_legend_handles_labels()
    from matplotlib.lines import Line2D

    handles += [Line2D([], [], color="k", linestyle="-", label="stable"),
                Line2D([], [], color="k", linestyle="--", label="unstable")]
    if ode is not None:
        handles += [Line2D([], [], color="k", linewidth=0.7, alpha=0.45, label="first order (multiple scales)"),
                    Line2D([], [], color="k", linewidth=2.2, label="full ODE (harmonic balance, Floquet)")]
    if modulated is not None and any(modulated):
        handles.append(Line2D([], [], color="k", linestyle=":", label="modulated response: envelope (first order)"))
    if sweeps is not None:
        handles += [Line2D([], [], color="k", marker="^", markerfacecolor="none", linestyle="",
                           label="ODE sweep up"),
                    Line2D([], [], color="k", marker="v", markerfacecolor="none", linestyle="", label="ODE sweep down")]
    for kind, (marker, text) in MARKERS.items():
        handles.append(Line2D([], [], color="k", marker=marker, linestyle="", label=text))
    handles.append(Line2D([], [], color="k", marker="s", markerfacecolor="none", linestyle="",
                          label="subcritical pitchfork"))
    axes[0].legend(handles=handles, fontsize=7, loc="best")
    if title or note:
        fig.suptitle(title + (f"\n{note}" if note else ""), fontsize=10)
    fig.tight_layout()
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_overlay(diagram: Diagram, path: str | pathlib.Path, *, sweeps=None, census=None,
                 title: str = "") -> pathlib.Path:
    """Continuation curves of ``diagram`` with full-ODE results on top.

    ``sweeps``: :class:`~tail_analysis.census.SweepResult` (up and down sweeps: triangles
    pointing the way of the sweep); ``census``: list of
    :class:`~tail_analysis.census.CensusResult` at points of the parameter (one dot per
    attractor, area growing with its basin fraction).
    """
    from .census import parameter_of

    def overlay(ax, col):
        if sweeps is not None:
            for direction, marker, color in (("up", "^", "tab:red"), ("down", "v", "tab:green")):
                rows = sweeps.direction == direction
                ok = rows & ~sweeps.escaped
                ax.plot(sweeps.parameter[ok], sweeps.amplitudes_ue[ok, col], marker, color=color, markersize=4,
                        linestyle="", label=f"ODE sweep {direction}" if col == 0 else None)
        for result in census or ():
            value = parameter_of(result.case, diagram.parameter_name)
            for att in result.attractors:
                if att.kind in ("escaped", "unsettled"):
                    continue
                ax.plot(value, att.amplitudes_ue[col], "o", color="k", markersize=3 + 9 * att.basin_fraction,
                        alpha=0.6, label="ODE census" if col == 0 else None)

    return plot_diagrams([diagram], ["theory (multiple scales)"], path, title=title, overlay=overlay)


def plot_basin_map(result, shape: tuple[int, int], path: str | pathlib.Path) -> pathlib.Path:
    """Basin map of a census over a grid of initial states.

    The census's first ``shape[0] * shape[1]`` initial states are an
    :func:`~tail_analysis.census.initial_grid` on the (u1, u2) slice at rest.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    n1, n2 = shape
    grid = result.initial_states[: n1 * n2]
    labels = result.attractor_of[: n1 * n2].reshape(n1, n2)
    used = sorted(set(labels.ravel().tolist()))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    cmap = ListedColormap([colors[i % len(colors)] for i in range(len(used))])
    index = np.searchsorted(used, labels)
    u1 = grid[:, 0].reshape(n1, n2)
    u2 = grid[:, 2].reshape(n1, n2)
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    ax.pcolormesh(u1, u2, index, cmap=cmap, shading="nearest", vmin=-0.5, vmax=len(used) - 0.5)
    from matplotlib.patches import Patch

    handles = []
    for j, a_i in enumerate(used):
        a = result.attractors[a_i]
        amps = ("" if a.kind in ("escaped", "unsettled")
                else " (" + ", ".join(f"{v:.0f}" for v in a.amplitudes_ue) + " ue)")
        share = 100.0 * np.mean(labels == a_i)
        handles.append(Patch(color=cmap(j), label=f"{a.kind}{amps}: {share:.0f} % of slice"))
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    case = result.case
    ax.set_title(f"basins of attraction, {case.case} at {case.amplitude_g:g} g, {case.frequency_hz:g} Hz "
                 "(tails released at rest)")
    ax.set_xlabel("right tail initial strain u1(0) (ue)")
    ax.set_ylabel("left tail initial strain u2(0) (ue)")
    fig.tight_layout()
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
