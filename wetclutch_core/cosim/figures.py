"""Figures of the co-simulation study (docs/figures/cosim_*.png), written atomically."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wetclutch_core.cosim.compare import ACCEPTANCE
from wetclutch_core.cosim.coupling import METHODS


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    from wetclutch_core.studies.plotting import save_figure_atomic

    save_figure_atomic(fig, path)
    _pyplot().close(fig)
    return path


def plot_error_vs_step(rows: list[dict], path: Path) -> Path:
    """|relative error| of t_e and t_d and the locked ripple / T_r vs the step, per method."""
    plt = _pyplot()
    steps = sorted({r["step_s"] for r in rows})
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    panels = (("engagement_time_rel", "engagement time |rel. error|", "engagement_time"),
              ("disengagement_time_rel", "disengagement time |rel. error|",
               "disengagement_time"),
              ("locked_torque_peak_to_peak_per_T_r", "locked torque peak-to-peak / T_r",
               "locked_ripple"))
    for ax, (key, title, limit) in zip(axes, panels, strict=True):
        for method in METHODS:
            by_step = {r["step_s"]: r for r in rows
                       if r["method"] == method and "error" not in r}
            values = np.array([abs(by_step[h]["difference"][key]) if h in by_step else math.nan
                               for h in steps], float)
            ax.loglog(steps, np.where(values == 0, 1e-9, values), "o-", label=method)
        ax.axhline(ACCEPTANCE[limit], color="k", ls="--", lw=0.8, label="acceptance")
        ax.axvline(1e-3, color="0.6", ls=":", lw=0.8)
        ax.set_xlabel("communication step h [s]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle("Coupled (pressure + clutch + compliant driveline) vs monolithic clutch FMU")
    fig.tight_layout()
    return _save(fig, path)


def plot_lockup(runs: dict, rows: list[dict], h: float, path: Path) -> Path:
    """Transmitted torque and slip around lock-up at step h, every method and monolithic."""
    plt = _pyplot()
    t_e = next(r["monolithic"]["engagement_time_s"] for r in rows
               if r["step_s"] == h and "error" not in r)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    lo, hi = t_e - 0.05, t_e + 0.25
    for method, style in (("monolithic", "k-"), ("jacobi", "C0-"), ("gauss-seidel", "C1--"),
                          ("implicit", "C2:")):
        run = runs.get((method, h))
        if run is None:
            continue
        mask = (run.times >= lo) & (run.times <= hi)
        axes[0].plot(run.times[mask], run["clutch.torque"][mask], style, lw=1, label=method)
        axes[1].plot(run.times[mask], run["clutch.slip"][mask], style, lw=1, label=method)
    axes[0].set_ylabel("transmitted torque [N m]")
    axes[1].set_ylabel("slip w1 - w_hub [rad/s]")
    axes[1].set_ylim(-5, 25)
    axes[1].set_xlabel("time [s]")
    axes[0].legend(loc="upper right")
    axes[0].set_title(f"Lock-up at h = {h * 1e3:g} ms: the shaft's torsional mode rings down")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_scenario(runs: dict, h: float, path: Path) -> Path:
    """The paper scenario: torque and speeds, Jacobi coupling vs monolithic."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    ax2 = ax.twinx()
    mono, coupled = runs.get(("monolithic", h)), runs.get(("jacobi", h))
    for run, style, label in ((mono, "k-", "monolithic"), (coupled, "C0--", "jacobi")):
        if run is not None:
            ax.plot(run.times, run["clutch.torque"], style, lw=1, label=f"torque, {label}")
            ax2.plot(run.times, run.shaft_speed, style, lw=0.8, alpha=0.6,
                     label=f"hub speed, {label}")
    if coupled is not None and "drivetrain.omega" in coupled.series:
        ax2.plot(coupled.times, coupled["drivetrain.omega"], "C3:", lw=1.2,
                 label="load speed, jacobi")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torque [N m]")
    ax2.set_ylabel("speed [rad/s]")
    ax.legend(loc="upper right")
    ax2.legend(loc="center right")
    ax.set_title(f"Paper scenario, Jacobi coupling vs monolithic, h = {h * 1e3:g} ms")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)
