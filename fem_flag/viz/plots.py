"""Matplotlib line plots from plain arrays (off-screen, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def convergence_png(h, series: dict, path: Path) -> Path:
    """Observables against the element size and their relative change per level, log-log.

    Parameters
    ----------
    h : element sizes (1/k), coarse to fine.
    series : name -> (values per level, relative change per level (first entry unused)).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = np.asarray(h, dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name, (values, change) in series.items():
        values = np.asarray(values, dtype=float)
        axes[0].plot(h, values / values[-1], "o-", label=name)
        axes[1].loglog(h[1:], np.asarray(change, dtype=float)[1:], "o-", label=name)
    axes[0].set(xscale="log", xlabel="h_body (1/k)", ylabel="value / finest", title="observables")
    axes[1].set(xlabel="h_body (1/k)", ylabel="relative change per level", title="convergence")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def sweep_png(x_label: str, panels: dict, path: Path, title: str = "") -> Path:
    """One panel per observable against a swept value, one line per value of the other axes.

    Parameters
    ----------
    x_label : name of the swept key on the x axis.
    panels : observable name -> list of (line label, x values, y values, y standard errors);
        x values may be numbers (log axis when positive and spanning more than a factor 20) or
        labels (categorical).
    path : PNG file written.
    title : figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (name, lines) in zip(axes.flat, panels.items()):
        xs_all = [x for _, xs, _, _ in lines for x in xs]
        numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs_all)
        cats = list(dict.fromkeys(str(x) for x in xs_all))
        for label, xs, ys, err in lines:
            xv = np.asarray(xs, dtype=float) if numeric else np.array([cats.index(str(x)) for x in xs], dtype=float)
            ax.errorbar(xv, np.asarray(ys, dtype=float), yerr=np.asarray(err, dtype=float), fmt="o-", ms=4,
                        capsize=3, label=label or None)
        if numeric and min(xs_all) > 0 and max(xs_all) > 20 * min(xs_all):
            ax.set_xscale("log")
        if not numeric:
            ax.set_xticks(range(len(cats)), cats)
        ax.set(xlabel=x_label, title=name)
        ax.grid(alpha=0.3)
        if any(label for label, *_ in lines):
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def tradeoff_png(panels: dict, path: Path, title: str = "", floors: dict | None = None) -> Path:
    """Relative error against wall time, log-log, one panel per observable, the Pareto front joined
    and its points labelled.

    Parameters
    ----------
    panels : observable -> list of (label, knob, wall time s, relative error or None, on the front).
    floors : observable -> relative uncertainty of the reference (a dashed line: errors below it
        are not resolved).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.2), squeeze=False)
    for ax, (name, pts) in zip(axes.flat, panels.items()):
        pts = [p for p in pts if p[3] is not None and p[3] > 0]
        knobs = list(dict.fromkeys(p[1] for p in pts))
        for j, knob in enumerate(knobs):
            sel = [p for p in pts if p[1] == knob]
            ax.loglog([p[2] for p in sel], [p[3] for p in sel], "o", ms=5, color=f"C{j % 10}", label=knob, alpha=0.8)
        front = sorted((p for p in pts if p[4]), key=lambda p: p[2])
        if front:
            ax.loglog([p[2] for p in front], [p[3] for p in front], "k-", lw=1, label="Pareto front")
            for p in front:
                ax.annotate(p[0], (p[2], p[3]), textcoords="offset points", xytext=(4, 4), fontsize=6)
        floor = (floors or {}).get(name)
        if floor:
            ax.axhline(floor, color="0.4", ls="--", lw=1, label="reference uncertainty")
        ax.set(xlabel="wall time (s, mesh cached)", ylabel=f"relative error of {name}", title=name)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
