"""Figures of a controller-only landscape (`tvox landscape`, `evo.landscape`).

  landscape_bodies.csv      one row per body: id, cells, features, final best fitness, rank
  landscape_distribution    histogram and empirical CDF of the bodies' final best fitness
  landscape_features        final best fitness against each body feature (voxels, actuators,
                            passive voxels, width, height of the filled cells): a box per value
  landscape_curves          best fitness over generations: median and 10-90 % band over bodies
  landscape_top_bodies      the best bodies, drawn in EvoGym colours with their fitness

Fitness is the stored (+5-shifted) R throughout.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..evo.landscape import bodies_of, body_features, body_string
from ..evo.storage import LandscapeDir
from .render import draw_body, new_figure
from .render import save_figure as _save

FEATURES = {"voxels": "voxels", "actuators": "actuators", "passive": "passive voxels (rigid + soft)",
            "width": "width (cells)", "height": "height (cells)"}


def landscape_table(frame: pd.DataFrame, size: int) -> pd.DataFrame:
    """Per body: body_id, body (row-major digits), features, final_fitness, rank (1 = best)."""
    last = frame.sort_values("generation").groupby("body_id", sort=True).tail(1).sort_values("body_id")
    ids = last["body_id"].to_numpy(np.int64)
    feats = body_features(ids, size)
    table = pd.DataFrame({"body_id": ids, "body": [body_string(b) for b in bodies_of(ids, size)]})
    for name in ("voxels", "actuators", "rigid", "soft", "width", "height"):
        table[name] = feats[name]
    table["passive"] = table["rigid"] + table["soft"]
    table["final_fitness"] = last["best_fitness"].to_numpy(np.float64)
    table["generations"] = int(frame["generation"].max())
    table["rank"] = table["final_fitness"].rank(ascending=False, method="min").astype(np.int64)
    return table.reset_index(drop=True)


def landscape_percentile(fitness, reference) -> np.ndarray:
    """Percentile rank (0..100) of each value of `fitness` in the landscape distribution
    `reference` (the bodies' final best fitness): 100 x (number of reference values below it +
    half the number equal to it) / len(reference), the mid-rank rule, so a value equal to every
    reference value sits at 50 and one above them all at 100. NaN for a NaN value; ValueError for
    an empty or non-finite reference."""
    ref = np.sort(np.asarray(reference, dtype=np.float64).ravel())
    if ref.size == 0 or not np.isfinite(ref).all():
        raise ValueError(f"the landscape reference needs at least one finite fitness, got {ref.size} values"
                         + ("" if ref.size == 0 else " with non-finite ones"))
    f = np.asarray(fitness, dtype=np.float64)
    below = np.searchsorted(ref, f, side="left")
    equal = np.searchsorted(ref, f, side="right") - below
    return np.where(np.isnan(f), np.nan, 100.0 * (below + 0.5 * equal) / ref.size)


def landscape_rank(fitness, reference) -> np.ndarray:
    """Rank (1 = best) each value of `fitness` would take among the `reference` bodies, as
    `landscape_table`'s rank: 1 + the number of reference values strictly greater."""
    ref = np.sort(np.asarray(reference, dtype=np.float64).ravel())
    f = np.asarray(fitness, dtype=np.float64)
    return (1 + ref.size - np.searchsorted(ref, f, side="right")).astype(np.int64)


def fig_landscape_distribution(table: pd.DataFrame, out_dir) -> list[Path]:
    f = np.sort(table["final_fitness"].to_numpy())
    fig = new_figure(figsize=(9.0, 3.6))
    ax, bx = fig.subplots(1, 2)
    ax.hist(f, bins=min(60, max(10, int(np.sqrt(len(f))))), color="#2F6DB5", edgecolor="white")
    for q, style in ((0.5, "-"), (0.9, "--"), (0.99, ":")):
        ax.axvline(np.quantile(f, q), color="#D9822B", linestyle=style, label=f"{int(q * 100)}th percentile")
    ax.set_xlabel("final best fitness")
    ax.set_ylabel("bodies")
    ax.legend(frameon=False, fontsize=8)
    bx.plot(f, np.arange(1, len(f) + 1) / len(f), color="#2F6DB5")
    bx.set_xlabel("final best fitness")
    bx.set_ylabel("fraction of bodies with fitness <= x")
    fig.suptitle(f"{len(f):,} bodies, {int(table['generations'].iloc[0])} generations of controller evolution each")
    return _save(fig, out_dir, "landscape_distribution")


def fig_landscape_features(table: pd.DataFrame, out_dir) -> list[Path]:
    fig = new_figure(figsize=(3.3 * len(FEATURES), 3.4))
    axes = fig.subplots(1, len(FEATURES), sharey=True)
    for ax, (col, label) in zip(axes, FEATURES.items()):
        values = sorted(table[col].unique())
        groups = [table.loc[table[col] == v, "final_fitness"].to_numpy() for v in values]
        ax.boxplot(groups, positions=values, widths=0.6, showfliers=len(table) <= 2000,
                   medianprops={"color": "#D9822B"})
        ax.plot(values, [g.max() for g in groups], "^", color="#3B9A57", markersize=4, label="best")
        ax.set_xlabel(label)
        ax.set_xticks(values)
    axes[0].set_ylabel("final best fitness")
    axes[0].legend(frameon=False, fontsize=8)
    return _save(fig, out_dir, "landscape_features")


def fig_landscape_curves(frame: pd.DataFrame, out_dir) -> list[Path]:
    q = frame.groupby("generation")["best_fitness"].quantile([0.1, 0.5, 0.9]).unstack()
    fig = new_figure(figsize=(5.0, 3.4))
    ax = fig.subplots()
    ax.fill_between(q.index, q[0.1], q[0.9], color="#8DB3E2", alpha=0.5, label="10-90 % of bodies")
    ax.plot(q.index, q[0.5], color="#2F6DB5", label="median body")
    ax.set_xlabel("generation")
    ax.set_ylabel("best fitness")
    ax.legend(frameon=False, fontsize=8)
    return _save(fig, out_dir, "landscape_curves")


def fig_landscape_top_bodies(table: pd.DataFrame, size: int, out_dir, n: int = 12) -> list[Path]:
    top = table.sort_values(["rank", "body_id"]).head(n)
    fig = new_figure(figsize=(1.6 * len(top), 2.0))
    axes = np.atleast_1d(fig.subplots(1, len(top)))
    for ax, (_, row), body in zip(axes, top.iterrows(), bodies_of(top["body_id"], size)):
        draw_body(ax, body)
        ax.set_title(f"#{row['rank']}  {row['final_fitness']:.2f}\nid {row['body_id']}", fontsize=7)
    return _save(fig, out_dir, "landscape_top_bodies")


def make_landscape_figures(directory, out_dir=None) -> dict:
    """Every landscape figure and landscape_bodies.csv from a landscape directory (default
    out_dir: DIRECTORY/figures); returns {'files': [...], 'table': the per-body table}."""
    store = LandscapeDir(directory)
    size = int(store.read_plan()["size"])
    frame = store.read()
    out_dir = Path(out_dir) if out_dir is not None else Path(directory) / "figures"
    out_dir.mkdir(parents=True, exist_ok=True)
    table = landscape_table(frame, size)
    csv = out_dir / "landscape_bodies.csv"
    table.to_csv(csv, index=False)
    files = [csv]
    files += fig_landscape_distribution(table, out_dir)
    files += fig_landscape_features(table, out_dir)
    files += fig_landscape_curves(frame, out_dir)
    files += fig_landscape_top_bodies(table, size, out_dir)
    return {"files": files, "table": table}


__all__ = ["landscape_table", "landscape_percentile", "landscape_rank", "make_landscape_figures", "fig_landscape_distribution", "fig_landscape_features",
           "fig_landscape_curves", "fig_landscape_top_bodies"]
