"""Figures of a fit: measured against replayed positions with the residuals, the
correlation matrix of the estimates, and the search's convergence."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trace_figure(path: str | Path, t: np.ndarray, measured: np.ndarray, fitted: np.ndarray,
                 start: np.ndarray | None, title: str, sigma_um: float) -> Path:
    """Positions (mm) of the three legs, measured against replayed on the fitted (and the
    start) plant, over their residuals (um) with the +-noise band.

    Parameters
    ----------
    path
        PNG file to write.
    t
        (N,) s.
    measured, fitted, start
        (N, 3) positions, m (``start`` may be None).
    title
        Figure title.
    sigma_um
        Noise level of the positions, um (drawn as a band on the residuals).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1]})
    for c in range(3):
        ax = axes[0, c]
        ax.plot(t, measured[:, c] * 1e3, color="0.6", lw=1.2, label="measured")
        if start is not None:
            ax.plot(t, start[:, c] * 1e3, color="tab:orange", lw=0.8, ls="--",
                    label="start plant")
        ax.plot(t, fitted[:, c] * 1e3, color="tab:blue", lw=0.8, label="fitted plant")
        ax.set_title(f"leg {c + 1}")
        ax.set_ylabel("x (mm)")
        res = (fitted[:, c] - measured[:, c]) * 1e6
        rms = float(np.sqrt(np.mean(res**2)))
        ax2 = axes[1, c]
        ax2.axhspan(-sigma_um, sigma_um, color="0.9", label="+-noise level")
        ax2.plot(t, res, color="tab:blue", lw=0.5, label=f"fitted - measured (RMS {rms:.1f} um)")
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("residual (um)")
        ax2.legend(fontsize=7, loc="upper right")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def correlation_figure(path: str | Path, names: Sequence[str], corr: np.ndarray,
                       limit: float) -> Path:
    """Heat map of the correlation matrix (P, P); |r| > ``limit`` marked."""
    plt = _pyplot()
    p = len(names)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.5 + 0.7 * p), max(3.5, 1.2 + 0.6 * p)))
    im = ax.imshow(corr, vmin=-1, vmax=1, cmap="RdBu_r")
    for i in range(p):
        for j in range(p):
            bad = i != j and abs(corr[i, j]) > limit
            ax.text(j, i, f"{corr[i, j]:.2f}", ha="center", va="center", fontsize=7,
                    fontweight="bold" if bad else "normal", color="k")
    ax.set_xticks(range(p), names, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(p), names, fontsize=7)
    ax.set_title(f"correlation of the estimates (bold: |r| > {limit:g})", fontsize=9)
    fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def convergence_figure(path: str | Path, costs: np.ndarray, start_cost: float,
                       final_cost: float) -> Path:
    """Best cost so far against replays (log scale), with the start and final costs."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    best = np.minimum.accumulate(np.asarray(costs, dtype=float))
    ax.semilogy(np.arange(1, len(best) + 1), best, color="tab:blue", label="best so far")
    ax.axhline(start_cost, color="tab:orange", ls="--", lw=1, label="start plant")
    ax.axhline(final_cost, color="tab:green", ls=":", lw=1, label="after the polish")
    ax.axhline(1.0, color="0.5", lw=0.8, label="noise floor (cost 1)")
    ax.set_xlabel("replays")
    ax.set_ylabel("mean squared scaled residual")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
