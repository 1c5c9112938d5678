"""Figures (matplotlib, Agg backend): the paper's Figure 3 panels for one run."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

RAD_S_TO_RPM = 60.0 / (2.0 * np.pi)


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (figures go to files)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure_atomic(fig, path: str | os.PathLike, dpi: int = 130) -> None:
    """Save a figure via a temporary file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def plot_figure3(result, path: str | os.PathLike) -> None:
    """Paper Figure 3: (a) speeds and pressure, (b) torques, (c) displacements, (d) gaps."""
    plt = pyplot()
    t = result.times
    n = result.params.n_pairs
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True)
    ax = axes[0, 0]
    ax.plot(t, result["omega_in"] * RAD_S_TO_RPM, label="input speed")
    ax.plot(t, result["omega_out"] * RAD_S_TO_RPM, label="output speed")
    ax.set_ylabel("speed [rpm]")
    ax2 = ax.twinx()
    ax2.plot(t, result["p_control"] / 1e6, "k--", lw=1, label="control pressure")
    ax2.set_ylabel("control pressure [MPa]")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="center right")
    ax.set_title("(a) speeds")
    ax = axes[0, 1]
    ax.plot(t, result["torque_friction"], label="friction torque")
    ax.plot(t, result["torque_viscous"], label="viscous torque")
    ax.plot(t, result["torque"], "k", lw=0.8, label="total")
    ax.set_ylabel("torque [N m]")
    ax.legend()
    ax.set_title("(b) torques")
    ax = axes[1, 0]
    cmap = plt.get_cmap("viridis")
    for i in range(n + 1):
        kind = "piston" if i == 0 else ("steel" if i % 2 else "friction")
        ax.plot(t, result[f"x_{i}"] * 1e3, color=cmap(i / max(n, 1)), label=f"{i} ({kind})")
    ax.set_ylabel("axial displacement [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, ncol=2, title="element")
    ax.set_title("(c) displacements")
    ax = axes[1, 1]
    gaps = result.gaps()
    for g in range(n + 1):
        ax.plot(t, gaps[:, g] * 1e3, color=cmap(g / max(n, 1)), label=f"h_{g}")
    ax.set_ylabel("gap [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("(d) gaps")
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.suptitle(f"wetclutch: {result.scenario.label}")
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
