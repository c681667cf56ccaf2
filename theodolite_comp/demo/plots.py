"""Step 5: the figures, as PNG files (matplotlib, Agg; no pyplot, no display needed).

* ``fig1_partials_AE.png``: dAR, dAP, dER, dEP over A ∈ [0°, 360°],
  E ∈ [-5°, 65°] at R = 3°, P = -3° (H = 198° does not enter), as the paper's
  Fig. 1, with the zero line and the |d| ≤ ε band the segments select;
* ``fig2_partials_RP.png``: the same over R, P ∈ [-3°, 3°] at A = 100°,
  E = 10°, as the paper's Fig. 2;
* ``fig5_swing_table_residuals.png``: residuals against the truth before and
  after compensation of one swing-table run (the paper's Fig. 5: sea state 3);
* ``fig6_mission_residuals.png``: the same for the mission segments (Fig. 6);
* ``ks_extrapolation.png``: stored ErrR, ErrP, ErrH against Ks, with the
  Eq. 14 fit the pre-mission decision used and its 95 % prediction band.

The partials come from :func:`theodolite_comp.method.partials.attitude_partials`,
the residuals from :mod:`theodolite_comp.demo.evaluate`, the fit from the
database's :meth:`~theodolite_comp.database.RegressionDatabase.extrapolate`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from theodolite_comp.demo.campaign import SwingTableRun
from theodolite_comp.demo.evaluate import Evaluation
from theodolite_comp.demo.mission import MissionSegment
from theodolite_comp.demo.pre_mission_stage import PreMissionResult
from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.method.extrapolation import Extrapolation, QuadraticFit
from theodolite_comp.method.partials import Partials, attitude_partials
from theodolite_comp.procedure.calibration_record import CalibrationRecord

DPI = 100
PARTIALS = (
    ("dar", "dAR", "∂CA/∂R"),
    ("dap", "dAP", "∂CA/∂P"),
    ("der", "dER", "∂CE/∂R"),
    ("dep", "dEP", "∂CE/∂P"),
)


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


@dataclass(frozen=True)
class PartialsView:
    """How a figure of the four partials is drawn: its labels, and what it marks.

    Attributes:
        xlabel: Label of the x axis.
        ylabel: Label of the y axis.
        title: The figure's title.
        eps: The |d| ≤ ε band hatched (``symmetric`` only).
        symmetric: A diverging map about zero with the zero line and the ε band (Fig. 1),
            else a sequential map with contours (Fig. 2).
        marker: A point (x, y) to mark with the partials' values there, or None.
        xticks: Ticks of the x axis, or None (matplotlib's).
    """

    xlabel: str
    ylabel: str
    title: str
    eps: float
    symmetric: bool
    marker: tuple[float, float] | None = None
    xticks: np.ndarray | None = None


def _partials_figure(
    x: np.ndarray, y: np.ndarray, partials: Partials, view: PartialsView
) -> Figure:
    """The four partials over the grid ``x`` × ``y``, one panel each."""
    eps, symmetric, marker, xticks = view.eps, view.symmetric, view.marker, view.xticks
    fig = Figure(figsize=(11.0, 7.5), layout="constrained")
    axes = fig.subplots(2, 2)
    for ax, (name, short, derivative) in zip(axes.flat, PARTIALS, strict=True):
        z = np.asarray(getattr(partials, name))
        if symmetric:
            vmax = float(np.nanpercentile(np.abs(z), 99.0))
            mesh = ax.pcolormesh(
                x, y, z, cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="auto", rasterized=True
            )
            ax.contour(x, y, z, levels=[0.0], colors="k", linewidths=1.0)
            ax.contourf(x, y, np.abs(z), levels=[0.0, eps], colors="none", hatches=["...."])
        else:
            mesh = ax.pcolormesh(x, y, z, cmap="viridis", shading="auto", rasterized=True)
            ax.contour(x, y, z, levels=8, colors="w", linewidths=0.6, alpha=0.7, linestyles="solid")
        cbar = fig.colorbar(mesh, ax=ax)
        cbar.set_label(f"{short} (rad/rad)")
        ax.set_title(f"{short} = {derivative}")
        ax.set_xlabel(view.xlabel)
        ax.set_ylabel(view.ylabel)
        if xticks is not None:
            ax.set_xticks(xticks)
        if marker is not None:
            ax.plot(*marker, marker="x", color="r", markersize=10, mew=2, clip_on=False)
            i = int(np.argmin(np.abs(x - marker[0])))
            j = int(np.argmin(np.abs(y - marker[1])))
            ax.annotate(
                f"{short} = {z[j, i]:+.4f}",
                marker,
                textcoords="offset points",
                xytext=(-120, 14),
                color="r",
                fontweight="bold",
                bbox={"boxstyle": "round", "fc": "w", "alpha": 0.8},
            )
    fig.suptitle(view.title)
    return fig


def partials_over_ae(path: Path, eps: float = 0.02) -> Path:
    """The paper's Fig. 1: partials over (A, E) at R = 3°, P = -3°."""
    a = np.arange(0.0, 360.01, 1.0)
    e = np.arange(-5.0, 65.01, 0.5)
    grid_a, grid_e = np.meshgrid(a, e)
    p = attitude_partials(
        np.radians(grid_a), np.radians(grid_e), math.radians(3.0), math.radians(-3.0)
    )
    view = PartialsView(
        xlabel="deck azimuth A (°)",
        ylabel="deck elevation E (°)",
        title=(
            "Fig. 1 (paper): partials of Eq. 4-5 over A, E at R = 3°, P = -3° "
            f"(H = 198° does not enter). Black: zero; dotted: |d| ≤ ε = {eps:g}"
        ),
        eps=eps,
        symmetric=True,
        xticks=np.arange(0, 361, 60),
    )
    fig = _partials_figure(a, e, p, view)
    return _save(fig, path)


def partials_over_rp(path: Path) -> Path:
    """The paper's Fig. 2: partials over (R, P) at A = 100°, E = 10°."""
    r = np.linspace(-3.0, 3.0, 121)
    p_deg = np.linspace(-3.0, 3.0, 121)
    grid_r, grid_p = np.meshgrid(r, p_deg)
    p = attitude_partials(
        math.radians(100.0), math.radians(10.0), np.radians(grid_r), np.radians(grid_p)
    )
    view = PartialsView(
        xlabel="roll R (°)",
        ylabel="pitch P (°)",
        title=(
            "Fig. 2 (paper): partials over R, P at A = 100°, E = 10° (H = 198°); "
            "x: METHOD.md test point R = 3°, P = -3°"
        ),
        eps=0.0,
        symmetric=False,
        marker=(3.0, -3.0),
    )
    fig = _partials_figure(r, p_deg, p, view)
    return _save(fig, path)


def _residual_axes(axes: Any, evaluation: Evaluation, title: str, after: str = "segmented") -> None:
    before, comp, floor = evaluation.before, evaluation.after[after], evaluation.after["floor"]
    for ax, which, label in zip(axes, ("azimuth", "elevation"), ("ΔA", "ΔE"), strict=True):
        b = to_arcsec(getattr(before, which))
        c = to_arcsec(getattr(comp, which))
        rb = float(np.sqrt(np.mean(b * b)))
        rc = float(np.sqrt(np.mean(c * c))) if c.size else math.nan
        rf_values = to_arcsec(getattr(floor, which))
        rf = float(np.sqrt(np.mean(rf_values * rf_values))) if rf_values.size else math.nan
        ax.plot(before.t_s, b, ".", ms=1.5, color="0.55", label=f"before (RMS {rb:.1f}″)")
        ax.plot(
            comp.t_s,
            c,
            ".",
            ms=1.5,
            color="tab:blue",
            label=f"after, segmented (RMS {rc:.1f}″; floor {rf:.1f}″)",
        )
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"{label} (″)")
        ax.set_title(f"{title}: {which}", fontsize=10)
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), markerscale=6, fontsize=8)
        ax.grid(alpha=0.3)


def swing_table_residuals(path: Path, run: SwingTableRun) -> Path:
    """The paper's Fig. 5: one swing-table run before and after compensation."""
    fig = Figure(figsize=(12.0, 6.5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    _residual_axes(
        axes,
        run.evaluation,
        f"swing table, sea state {run.sea_state} "
        f"({run.run.name}, Ks {run.record.sea_state_ks:.2f})",
    )
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        "Fig. 5 (paper): swing table, residuals against the true direction\n"
        "before and after compensation with the run's own segmented regression"
    )
    return _save(fig, path)


def mission_residuals(path: Path, segments: Sequence[MissionSegment]) -> Path:
    """The paper's Fig. 6: the mission segments before and after compensation."""
    fig = Figure(figsize=(15.0, 3.0 * max(1, len(segments)) + 0.8), layout="constrained")
    axes = fig.subplots(max(1, len(segments)), 2, squeeze=False)
    for row, segment in zip(axes, segments, strict=False):
        _residual_axes(row, segment.evaluation, f"mission segment {segment.number}")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    cal = segments[0].in_force if segments else None
    fig.suptitle(
        "Fig. 6 (paper): mission segments, residuals against the true direction\n"
        "before and after compensation with the calibration in force"
        + (f" (the {cal.decision} pre-mission result)" if cal else " (none)")
    )
    return _save(fig, path)


def _band(fit: QuadraticFit, ks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = zip(*(fit.band(float(k)) for k in ks), strict=True)
    return np.asarray(lo), np.asarray(hi)


def ks_extrapolation(
    path: Path,
    swing: Sequence[SwingTableRun],
    pre: PreMissionResult,
) -> Path:
    """Stored results against Ks with the Eq. 14 fit the pre-mission decision used."""
    fits = [c for c in pre.extrapolations if c.fit is not None]
    fit: Extrapolation | None = fits[-1].fit if fits else None
    fig = Figure(figsize=(13.0, 4.6), layout="constrained")
    axes = fig.subplots(1, 3)
    ks_all = [r.record.sea_state_ks for r in swing if math.isfinite(r.record.sea_state_ks)]
    ks_max = max([*ks_all, pre.run.scenario.truth.ks, 1.0])
    grid = np.linspace(0.0, 1.05 * ks_max, 200)
    model = swing[0].run.scenario.config.errors if swing else pre.run.scenario.config.errors
    law = np.array([model.constant_bias(float(k)) for k in grid])
    attempts: list[CalibrationRecord] = [
        r
        for r in pre.machine.records
        if math.isfinite(r.err_roll) and math.isfinite(r.sea_state_ks)
    ]
    for i, (ax, axis, name) in enumerate(
        zip(axes, ("roll", "pitch", "heading"), ("ErrR", "ErrP", "ErrH"), strict=True)
    ):
        values = [to_arcsec(getattr(r.record, f"err_{axis}")) for r in swing if r.outcome]
        ks = [r.record.sea_state_ks for r in swing if r.outcome]
        ax.plot(ks, values, "o", ms=5, color="tab:blue", label="swing-table results (stored)")
        if fit is not None:
            q: QuadraticFit = getattr(fit, axis)
            ax.plot(
                grid,
                to_arcsec([q.value(float(k)) for k in grid]),
                color="tab:orange",
                label="Eq. 14 fit (at the decision)",
            )
            lo, hi = _band(q, grid)
            if np.all(np.isfinite(lo)):
                ax.fill_between(
                    grid,
                    to_arcsec(lo),
                    to_arcsec(hi),
                    color="tab:orange",
                    alpha=0.2,
                    label="95 % prediction band",
                )
        ax.plot(
            grid,
            to_arcsec(law[:, i]),
            "--",
            color="0.3",
            lw=1.0,
            label="simulator's injected constant bias (truth)",
        )
        for r in attempts:
            ax.plot(
                r.sea_state_ks,
                to_arcsec(getattr(r, f"err_{axis}")),
                "*" if r.decision != "failed" else "X",
                ms=11,
                color="tab:green" if r.decision != "failed" else "tab:red",
                label=f"pre-mission: {r.decision}",
            )
        ax.axvline(
            pre.run.scenario.truth.ks,
            color="tab:green",
            lw=0.8,
            ls=":",
            label="pre-mission Ks (true motion)",
        )
        ax.set_xlabel("Ks (Eq. 13)")
        ax.set_ylabel(f"{name} (″)")
        ax.set_title(f"{name} against Ks")
        ax.grid(alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles, strict=True))
        ax.legend(unique.values(), unique.keys(), fontsize=8)
    fig.suptitle("Regression database: stored results against Ks and the Eq. 14 extrapolation")
    return _save(fig, path)


def write_plots(
    directory: Path,
    swing: Sequence[SwingTableRun],
    pre: PreMissionResult,
    mission: Sequence[MissionSegment],
) -> list[Path]:
    """Every figure into ``directory``; returns their paths."""
    directory.mkdir(parents=True, exist_ok=True)
    out = [
        partials_over_ae(directory / "fig1_partials_AE.png"),
        partials_over_rp(directory / "fig2_partials_RP.png"),
    ]
    shown = [r for r in swing if r.sea_state == 3] or list(swing)
    if shown:
        out.append(swing_table_residuals(directory / "fig5_swing_table_residuals.png", shown[0]))
    if mission:
        out.append(mission_residuals(directory / "fig6_mission_residuals.png", mission))
    out.append(ks_extrapolation(directory / "ks_extrapolation.png", swing, pre))
    return out
