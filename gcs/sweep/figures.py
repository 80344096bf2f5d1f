"""Campaign figures (PNG): the RMS error distribution per law (histogram and CDF), a box plot,
and with `--grid` the robustness map of every law (RMS true error over the two axes, failed
cells marked). The worst-case trajectories are drawn by `gcs.sweep.worst`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcs.sweep.scenario import CampaignConfig
from gcs.sweep.space import PARAMS, Space

Row = dict[str, Any]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rms_cm(rows: Sequence[Row], law: str) -> np.ndarray[Any, Any]:
    v = np.array([r["err_truth_rms_m"] for r in rows if r["law"] == law], dtype=float) * 100.0
    return np.where(np.isfinite(v), v, np.inf)


def _label(name: str) -> str:
    p = PARAMS.get(name)
    if p is None:
        return name
    return f"{name} error (%)" if p.kind == "relative" else f"{name} ({p.unit})"


def write_figures(rows: Sequence[Row], cfg: CampaignConfig, space: Space, out: Path) -> list[Path]:
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    laws = [law for law in cfg.laws if any(r["law"] == law for r in rows)]

    fig, (ax_h, ax_c) = plt.subplots(1, 2, figsize=(12, 4.5))
    finite = np.concatenate([_rms_cm(rows, law) for law in laws])
    finite = finite[np.isfinite(finite) & (finite > 0)]
    lo, hi = (finite.min(), finite.max()) if finite.size else (1e-3, 1.0)
    bins = np.logspace(np.log10(lo), np.log10(hi * 1.0001), 40)
    for law in laws:
        v = _rms_cm(rows, law)
        ax_h.hist(v[np.isfinite(v)], bins=bins, histtype="step", label=law)
        s = np.sort(v)
        ax_c.step(s, np.arange(1, s.size + 1) / s.size, where="post", label=law)
    for ax in (ax_h, ax_c):
        ax.set_xscale("log")
        ax.set_xlabel("RMS true position error (cm)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    ax_h.set_ylabel("flights")
    ax_c.set_ylabel("fraction of flights (CDF; diverged = never)")
    fig.suptitle(f"{len(rows) // max(len(laws), 1)} samples per law, {cfg.plant} plant")
    paths.append(_save(plt, fig, out / "rms_distribution.png"))

    fig, ax = plt.subplots(figsize=(8, 4.5))
    data = [np.clip(_rms_cm(rows, law), 0.0, 1e4) for law in laws]
    ax.boxplot(data, whis=(5, 95), showfliers=True)
    ax.set_xticks(range(1, len(laws) + 1), laws)
    ax.set_yscale("log")
    ax.set_ylabel("RMS true position error (cm), whiskers p5-p95")
    ax.grid(True, which="both", alpha=0.3)
    paths.append(_save(plt, fig, out / "rms_boxplot.png"))
    if space.grid:
        paths.extend(_maps(plt, rows, laws, space, out))
    return paths


def _maps(plt: Any, rows: Sequence[Row], laws: list[str], space: Space, out: Path) -> list[Path]:
    """One heat map per law: log RMS true error over the grid, failed cells hatched in black."""
    from matplotlib.colors import LogNorm

    a, b = space.grid
    xa = np.linspace(float(a.lo), float(a.hi), a.count)
    xb = np.linspace(float(b.lo), float(b.hi), b.count)
    scale_a, scale_b = _scale(a.name), _scale(b.name)
    cols = min(len(laws), 3)
    nrow = -(-len(laws) // cols)
    fig, axes = plt.subplots(nrow, cols, figsize=(5.2 * cols, 4.4 * nrow), squeeze=False)
    norm = LogNorm(vmin=0.1, vmax=100.0)
    for ax, law in zip(axes.flat, laws, strict=False):
        grid = np.full((a.count, b.count), np.nan)
        failed = np.zeros((a.count, b.count), dtype=bool)
        for r in rows:
            if r["law"] != law:
                continue
            i, j = divmod(int(r["sample"]), b.count)
            grid[i, j] = 100.0 * r["err_truth_rms_m"]
            failed[i, j] = r["completed"] != 1.0
        shown = np.where(failed, np.nan, np.clip(grid, 0.1, 100.0))
        mesh = ax.pcolormesh(
            xb * scale_b, xa * scale_a, shown, norm=norm, cmap="viridis", shading="nearest"
        )
        fy, fx = np.nonzero(failed)
        ax.scatter(
            xb[fx] * scale_b, xa[fy] * scale_a, marker="x", color="red", s=12, label="failed"
        )
        ax.set_title(f"{law}: {int((~failed).sum())}/{failed.size} fly")
        ax.set_xlabel(_label(b.name))
        ax.set_ylabel(_label(a.name))
        fig.colorbar(mesh, ax=ax, label="RMS true error (cm)")
    for ax in list(axes.flat)[len(laws) :]:
        ax.set_visible(False)
    return [_save(plt, fig, out / "robustness_map.png")]


def _scale(name: str) -> float:
    """Percent for relative parameters (stored as fractions), 1 for the rest."""
    p = PARAMS.get(name)
    return 100.0 if p is not None and p.kind == "relative" else 1.0


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
