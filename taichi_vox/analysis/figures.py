"""The paper's figures from loaded runs; every figure also returns the numbers it plotted.

Each ``fig_*`` function takes the data (a `RunData`, or a path / list of paths to load) and
an output directory, writes ``<name>.png`` and ``<name>.pdf`` there and returns a list of
row dicts (keys: figure, setting, group, group_b, statistic, value, low, high, n, p_value,
mark, seed -- unused keys are absent) for ``summary.csv``. A function raises `FigureSkipped`
(a ValueError) when the data it needs is absent; `make_all_figures` runs them all, logs and
records the skipped ones, and writes ``summary.csv`` and ``runs.csv`` (one row per run).
Brackets are drawn for significant pairs only (``show_ns=True`` draws all); summary.csv holds
every tested pair with its P-value and mark.

Figures (file names):
  fitness_over_time    mean best-so-far fitness across seeds with a 95% bootstrap CI per
                       co-optimisation controller, one panel per setting (full curves also in
                       fitness_over_time_curves.csv)
  diversity_over_time  per setting (rows): best-so-far fitness and the population's
                       morphological diversity per generation (mean pairwise Hamming distance,
                       distinct bodies, material entropy per cell, age of the oldest Pareto-front
                       member; see `taichi_vox.evo.diversity`), mean across seeds with a 95%
                       bootstrap CI per co-optimisation controller, on the runs that recorded
                       diversity (curves also in diversity_over_time_curves.csv); skipped when
                       no run did (runs written before diversity tracking)
  final_fitness        final champions' fitness: box + strip, mean in dark red, Wilcoxon
                       rank-sum brackets between controllers
  generations_to_85    generations to reach 85% of the run's final best-so-far fitness
  tsne                 t-SNE of one-hot champion bodies per setting, coloured by controller,
                       mean intra-cluster distance in the legend
  champion_bodies      every co-optimisation champion's body in EvoGym colours
  retrain              per setting: modular co-opt, modular retrained on modular bodies,
                       modular retrained on fixed bodies, fixed co-opt (+ fixed controller on
                       modular bodies when present), with rank-sum marks
  transfer_matrix      source task x target task: median champion fitness over seeds with a
                       95% bootstrap CI of the median per cell, one panel per controller and
                       source controller; off-diagonal cells are transfer runs ('modular on
                       fixed bodies': `tvox retrain --from-champions RUNS --env OTHER`, config
                       source_env) or champion bodies scored in another task ('fixed scored on
                       modular bodies': the evaluate-*-on-OTHER.csv tables of `tvox evaluate
                       --env OTHER` found under the same paths); the diagonal is the same-task
                       retrain (`tvox retrain` without --env) in a retrained panel and the source
                       co-optimisation runs' own champions in a scored panel (only when the
                       controller is the bodies' own); cells also in transfer_matrix.csv. Drawn
                       by default only when either kind is loaded; asked for by name without
                       them it is skipped with a note

  archive_heatmap      the final MAP-Elites archives (`tvox evolve --algorithm map-elites`): per
                       setting and controller, the best elite fitness per cell of voxel count x
                       actuator fraction over the seeds, with the mean coverage; drawn by default
                       only when such runs are loaded

Co-optimisation groups are the controllers (AFPO runs) and, for runs of another search
strategy, '<controller> (<algorithm>)', e.g. 'fixed (map-elites)': every figure that draws
co-optimisation groups draws and labels those too.

Fitness is the stored (shifted, +5) fitness throughout.
"""
from __future__ import annotations

import json
import logging
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from . import stats as S
from .render import draw_body, material_legend_handles, new_figure, save_figure
from ..evo.storage import DIVERSITY_COLUMNS
from ..evo.settings import setting_label, setting_name
from .runs import COOPT_GROUPS, RunData, as_run_data, base_group, order_groups, order_settings

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = ["figure", "setting", "group", "group_b", "statistic", "value", "low", "high",
                   "n", "p_value", "mark", "seed"]
FIGURE_NAMES = ("fitness_over_time", "diversity_over_time", "final_fitness", "generations_to_85", "tsne",
                "champion_bodies", "retrain", "transfer_matrix")
GROUP_COLORS = {
    "fixed": "#D9822B",
    "modular": "#2F6DB5",
    "global": "#3B9A57",
    "ppo": "#B5403A",
    "modular retrained on modular bodies": "#8DB3E2",
    "modular retrained on fixed bodies": "#8E5BB5",
    "global retrained on global bodies": "#9FD4A9",
    "global retrained on fixed bodies": "#5E8C6A",
    "fixed controller on modular bodies": "#E9B98A",
    "retrained": "#8C8C8C",
}
_EXTRA_COLORS = ["#C44E52", "#64B5CD", "#8172B3", "#CCB974", "#937860", "#DA8BC3", "#4C72B0"]
MEAN_COLOR = "#8B0000"


class FigureSkipped(ValueError):
    """The data needed by a figure is not there (the message says what is missing)."""


# ---------------------------------------------------------------- helpers

def group_color(group: str) -> str:
    if group in GROUP_COLORS:
        return GROUP_COLORS[group]
    return _EXTRA_COLORS[sum(map(ord, group)) % len(_EXTRA_COLORS)]


def _label(group: str, width: int = 12) -> str:
    """Short multi-line tick label of a group."""
    g = group.replace(" controller on ", " ctrl. on ").replace(" retrained on ", " retrained\non ")
    return "\n".join(line for part in g.split("\n") for line in (textwrap.wrap(part, width) or [part]))


def _title(setting: str) -> str:
    """'W5 (Walker-v0, 5×5)', 'Climber-v0, 5×5': from the task registry (see `setting_label`)."""
    return setting_label(setting)


_save = save_figure


def _panels(n: int, panel_size=(4.2, 3.4), max_cols: int = 4):
    ncols = min(max_cols, n)
    nrows = math.ceil(n / ncols)
    fig = new_figure(figsize=(panel_size[0] * ncols, panel_size[1] * nrows))
    axes = [fig.add_subplot(nrows, ncols, k + 1) for k in range(n)]
    return fig, axes


def _row(figure: str, setting, group, statistic: str, value, **kw) -> dict:
    d = {"figure": figure, "setting": setting, "group": group, "statistic": statistic,
         "value": None if value is None else float(value)}
    d.update(kw)
    return d


def algorithm_group(group: str) -> tuple[str, str] | None:
    """(controller, algorithm) of a co-optimisation group of another search strategy than AFPO
    ('fixed (map-elites)' -> ('fixed', 'map-elites'), as `evo.loop.run_config_of` names them),
    else None."""
    from ..evo.settings import ALGORITHM_NAMES

    head, _, tail = base_group(group).partition(" (")
    if head in COOPT_GROUPS and tail.endswith(")") and tail[:-1] in ALGORITHM_NAMES:
        return head, tail[:-1]
    return None


def coopt_groups(groups) -> list[str]:
    """The co-optimisation groups among `groups`: the controllers (AFPO, PPO) and every algorithm's,
    also where a place tells a repeated name apart ('modular [runs/sig]')."""
    return [g for g in groups if base_group(g) in COOPT_GROUPS or algorithm_group(g) is not None]


def _coopt(data: RunData, groups=None) -> RunData:
    """The co-optimisation runs (every controller and strategy), or those of `groups`."""
    if groups is None:
        if "coopt" in data.runs.columns:
            return data.subset(data.runs["coopt"].astype(bool))
        groups = coopt_groups(data.runs["group"].unique())
    return data.subset(data.runs["group"].isin(list(groups)))


def _draw_brackets(ax, positions: dict, tests: pd.DataFrame, top: float, span: float,
                   show_ns: bool = False) -> float:
    """Significance brackets above the boxes; returns the highest y used."""
    rows = [r for r in tests.itertuples() if (show_ns or r.mark != "ns")
            and r.group_a in positions and r.group_b in positions]
    rows.sort(key=lambda r: abs(positions[r.group_a] - positions[r.group_b]))
    step = 0.13 * span
    y = top + 0.4 * step
    levels: list[list[tuple[float, float]]] = []
    highest = top
    for r in rows:
        a, b = sorted((positions[r.group_a], positions[r.group_b]))
        lvl = 0
        while lvl < len(levels) and any(not (b < lo - 0.05 or a > hi + 0.05) for lo, hi in levels[lvl]):
            lvl += 1
        if lvl == len(levels):
            levels.append([])
        levels[lvl].append((a, b))
        yy = y + lvl * step
        ax.plot([a + 0.04, a + 0.04, b - 0.04, b - 0.04], [yy - 0.2 * step, yy, yy, yy - 0.2 * step],
                color="#333333", lw=0.9)
        ax.text((a + b) / 2, yy + 0.02 * step, r.mark, ha="center", va="bottom", fontsize=8)
        highest = max(highest, yy + 0.7 * step)
    return highest


def _box_strip(ax, samples: dict, tests: pd.DataFrame, ylabel: str, show_ns: bool = False,
               seed: int = 0) -> None:
    names = list(samples)
    pos = {g: k for k, g in enumerate(names)}
    data = [np.asarray(samples[g], dtype=float) for g in names]
    data = [d[~np.isnan(d)] for d in data]
    bp = ax.boxplot(data, positions=list(range(len(names))), widths=0.55, showfliers=False,
                    patch_artist=True, medianprops={"color": "#222222"})
    for patch, g in zip(bp["boxes"], names):
        patch.set_facecolor(group_color(g))
        patch.set_alpha(0.35)
        patch.set_edgecolor("#333333")
    rng = np.random.default_rng(seed)
    for k, (g, d) in enumerate(zip(names, data)):
        if len(d):
            ax.scatter(k + rng.uniform(-0.14, 0.14, len(d)), d, s=16, color=group_color(g),
                       edgecolor="#222222", linewidth=0.4, zorder=3)
            ax.scatter([k], [d.mean()], marker="D", s=30, color=MEAN_COLOR, zorder=4,
                       label="mean" if k == 0 else None)
    allv = np.concatenate([d for d in data if len(d)]) if any(len(d) for d in data) else np.zeros(1)
    lo, hi = float(allv.min()), float(allv.max())
    span = hi - lo if hi > lo else max(1.0, abs(hi))
    top = _draw_brackets(ax, pos, tests, hi, span, show_ns=show_ns)
    ax.set_ylim(lo - 0.08 * span, max(top, hi + 0.08 * span))
    ax.set_xticks(list(range(len(names))))
    ax.set_xticklabels([_label(g) for g in names], fontsize=8)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)


def _sample_rows(figure, setting, samples: dict, tests: pd.DataFrame, statistic: str, n_boot, seed):
    rows = []
    for g, v in samples.items():
        v = np.asarray(v, dtype=float)
        m, lo, hi = S.bootstrap_ci(v, n_boot=n_boot, seed=seed)
        rows.append(_row(figure, setting, g, f"mean_{statistic}", m, low=lo, high=hi,
                         n=int(np.sum(~np.isnan(v)))))
        rows.append(_row(figure, setting, g, f"median_{statistic}",
                         np.nanmedian(v) if np.any(~np.isnan(v)) else np.nan, n=int(np.sum(~np.isnan(v)))))
    for r in tests.itertuples():
        rows.append(_row(figure, setting, r.group_a, "ranksums_statistic", r.statistic,
                         group_b=r.group_b, p_value=r.p_value, mark=r.mark, n=int(r.n_a + r.n_b)))
    return rows


# ---------------------------------------------------------------- (1) fitness over time

def fig_fitness_over_time(data, out_dir, *, groups: Sequence[str] | None = None, n_boot: int = 1000,
                          seed: int = 0, name: str = "fitness_over_time") -> list[dict]:
    """Mean best-so-far fitness across seeds (95% bootstrap CI shaded), one line per group,
    one panel per setting. Also writes ``<name>_curves.csv`` (every generation)."""
    data = _coopt(as_run_data(data), groups)
    if not len(data):
        raise FigureSkipped("no co-optimisation runs")
    curves = S.mean_curves(data.history, by=("setting", "group"), n_boot=n_boot, seed=seed)
    if curves.empty:
        raise FigureSkipped("no history rows")
    settings = order_settings(curves["setting"].unique())
    fig, axes = _panels(len(settings))
    rows = []
    for ax, setting in zip(axes, settings):
        c = curves[curves["setting"] == setting]
        for g in order_groups(c["group"].unique()):
            cg = c[c["group"] == g]
            col = group_color(g)
            ax.fill_between(cg["generation"], cg["low"], cg["high"], color=col, alpha=0.25, lw=0)
            ax.plot(cg["generation"], cg["mean"], color=col, lw=1.6, label=f"{g} (n={int(cg['n_runs'].iloc[0])})")
            last = cg.iloc[-1]
            rows.append(_row(name, setting, g, "final_mean_best_so_far", last["mean"], low=last["low"],
                             high=last["high"], n=int(last["n_runs"]), generation=int(last["generation"])))
        ax.set_title(_title(setting))
        ax.set_xlabel("generation")
        ax.set_ylabel("best fitness so far")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    _save(fig, out_dir, name)
    curves.to_csv(Path(out_dir) / f"{name}_curves.csv", index=False)
    return rows


# ---------------------------------------------------------------- (1b) diversity over time

DIVERSITY_PANELS = {  # history column -> y label, left to right after best-so-far fitness
    "mean_hamming": "mean pairwise Hamming\n(fraction of cells)",
    "distinct_bodies": "distinct bodies",
    "material_entropy": "material entropy\nper cell (bits)",
    "oldest_front_age": "age of oldest\nPareto-front member",
}
assert set(DIVERSITY_PANELS) == set(DIVERSITY_COLUMNS)


def _diversity_history(data: RunData) -> pd.DataFrame:
    """History rows of the runs that recorded diversity, from their first recorded generation
    (a run resumed from before diversity tracking has NaN in its earlier rows)."""
    h = data.history
    if not set(DIVERSITY_COLUMNS) <= set(h.columns):
        return h.iloc[0:0]
    return h[h[list(DIVERSITY_COLUMNS)].notna().all(axis=1)]


def fig_diversity_over_time(data, out_dir, *, groups: Sequence[str] | None = None, n_boot: int = 1000,
                            seed: int = 0, name: str = "diversity_over_time") -> list[dict]:
    """Best-so-far fitness next to the population's diversity over generations: one row of
    panels per setting, one line per group (mean across seeds, 95% bootstrap CI of whole
    curves shaded). Only runs with diversity columns and only the generations every such run
    of a group recorded are drawn (the legend gives the number of runs). Also writes
    ``<name>_curves.csv`` (columns: metric, setting, group, generation, mean, low, high, n_runs)."""
    data = _coopt(as_run_data(data), groups)
    if not len(data):
        raise FigureSkipped("no co-optimisation runs")
    h = _diversity_history(data)
    if h.empty:
        raise FigureSkipped(f"no run records diversity (history.parquet without {', '.join(DIVERSITY_COLUMNS)}: "
                            "runs written before diversity tracking)")
    metrics = {"best_so_far": "best fitness so far", **DIVERSITY_PANELS}
    curves = pd.concat([S.mean_curves(h, by=("setting", "group"), n_boot=n_boot, seed=seed, value=m)
                        .assign(metric=m) for m in metrics], ignore_index=True)
    if curves.empty:
        raise FigureSkipped("no generation recorded by every run of a group")
    curves = curves[["metric"] + [c for c in curves.columns if c != "metric"]]
    settings = order_settings(curves["setting"].unique())
    fig = new_figure(figsize=(3.3 * len(metrics), 2.7 * len(settings)))
    rows = []
    for i, setting in enumerate(settings):
        for j, (metric, ylabel) in enumerate(metrics.items()):
            ax = fig.add_subplot(len(settings), len(metrics), i * len(metrics) + j + 1)
            c = curves[(curves["setting"] == setting) & (curves["metric"] == metric)]
            for g in order_groups(c["group"].unique()):
                cg = c[c["group"] == g]
                col = group_color(g)
                ax.fill_between(cg["generation"], cg["low"], cg["high"], color=col, alpha=0.25, lw=0)
                ax.plot(cg["generation"], cg["mean"], color=col, lw=1.4,
                        label=f"{g} (n={int(cg['n_runs'].iloc[0])})")
                last = cg.iloc[-1]
                rows.append(_row(name, setting, g, f"final_mean_{metric}", last["mean"], low=last["low"],
                                 high=last["high"], n=int(last["n_runs"]), generation=int(last["generation"])))
            ax.set_ylabel(ylabel, fontsize=8)
            ax.grid(alpha=0.3)
            if i == len(settings) - 1:
                ax.set_xlabel("generation")
            if j == 0:
                ax.set_title(_title(setting), fontsize=9, loc="left")
                ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    _save(fig, out_dir, name)
    curves.to_csv(Path(out_dir) / f"{name}_curves.csv", index=False)
    return rows


# ---------------------------------------------------------------- (2) final fitness

def _per_setting_samples(runs: pd.DataFrame, column: str, groups_order=None) -> dict:
    out = {}
    for setting in order_settings(runs["setting"].unique()):
        r = runs[runs["setting"] == setting]
        names = order_groups(r["group"].unique()) if groups_order is None else \
            [g for g in groups_order if g in set(r["group"])]
        out[setting] = {g: r.loc[r["group"] == g, column].to_numpy(dtype=float) for g in names}
    return out


def fig_final_fitness(data, out_dir, *, groups: Sequence[str] | None = None, n_boot: int = 1000,
                      seed: int = 0, show_ns: bool = False, name: str = "final_fitness") -> list[dict]:
    """Final champions' fitness per group and setting (box + strip, mean in dark red) with
    Wilcoxon rank-sum brackets (significant pairs; all pairs with `show_ns`)."""
    data = _coopt(as_run_data(data), groups)
    if not len(data):
        raise FigureSkipped("no co-optimisation runs")
    per = _per_setting_samples(data.runs, "final_fitness")
    return _final_fitness_panels(per, out_dir, name, None, (3.4, 3.6), 4, show_ns, n_boot, seed)


def _final_fitness_panels(per: dict, out_dir, name: str, pairs, panel_size, max_cols: int, show_ns: bool,
                          n_boot: int, seed: int) -> list[dict]:
    """One box/strip panel of final fitness per setting, with rank-sum brackets; returns summary rows."""
    fig, axes = _panels(len(per), panel_size=panel_size, max_cols=max_cols)
    rows = []
    for ax, (setting, samples) in zip(axes, per.items()):
        tests = S.pairwise_ranksums(samples, pairs=pairs)
        _box_strip(ax, samples, tests, "final best fitness", show_ns=show_ns, seed=seed)
        ax.set_title(_title(setting), fontsize=10)
        rows += _sample_rows(name, setting, samples, tests, "final_fitness", n_boot, seed)
    axes[0].legend(fontsize=8, loc="best")
    fig.tight_layout()
    _save(fig, out_dir, name)
    return rows


# ---------------------------------------------------------------- (3) generations to 85 %

def fig_generations_to_85(data, out_dir, *, groups: Sequence[str] | None = None, fraction: float = 0.85,
                          n_boot: int = 1000, seed: int = 0, show_ns: bool = False,
                          name: str = "generations_to_85") -> list[dict]:
    """Generations each run needed to reach `fraction` of its final best-so-far fitness."""
    data = _coopt(as_run_data(data), groups)
    if not len(data):
        raise FigureSkipped("no co-optimisation runs")
    g85 = S.generations_to_85(data.history, fraction=fraction)
    per = _per_setting_samples(g85, "generation_to_85")
    fig, axes = _panels(len(per), panel_size=(3.4, 3.6))
    rows = []
    for ax, (setting, samples) in zip(axes, per.items()):
        tests = S.pairwise_ranksums(samples)
        _box_strip(ax, samples, tests, f"generations to {fraction:.0%} of final", show_ns=show_ns, seed=seed)
        ax.set_title(_title(setting), fontsize=10)
        rows += _sample_rows(name, setting, samples, tests, "generations_to_85", n_boot, seed)
    for r in g85.itertuples():
        rows.append(_row(name, r.setting, r.group, "generation_to_85", r.generation_to_85,
                         seed=r.seed, n=1))
    axes[0].legend(fontsize=8, loc="best")
    fig.tight_layout()
    _save(fig, out_dir, name)
    return rows


# ---------------------------------------------------------------- (4) t-SNE

def fig_tsne(data, out_dir, *, groups: Sequence[str] | None = None, seed: int = 0,
             perplexity: float | None = None, name: str = "tsne") -> list[dict]:
    """t-SNE of one-hot champion bodies per setting, coloured by group; mean intra-cluster
    pairwise distance (in the embedding) per group in the legend."""
    data = _coopt(as_run_data(data), groups)
    runs = data.runs[data.runs["champion_body"].notna()]
    counts = runs.groupby("setting").size()
    if runs.empty or counts.max() < 2:
        raise FigureSkipped("fewer than 2 co-optimisation champion bodies in every setting")
    single = sorted(counts[counts < 2].index)
    if single:
        log.warning("tsne: left out %s (one champion body each: nothing to embed)", ", ".join(single))
    runs = runs[runs["setting"].isin(set(counts[counts >= 2].index))]
    points, dists = S.tsne_bodies(runs, groups=list(runs["group"].unique()), seed=seed, perplexity=perplexity)
    if points.empty:
        raise FigureSkipped("no setting whose champion bodies share one shape")
    settings = order_settings(points["setting"].unique())
    fig, axes = _panels(len(settings), panel_size=(3.8, 3.6))
    rows = []
    for ax, setting in zip(axes, settings):
        p = points[points["setting"] == setting]
        d = dists[dists["setting"] == setting].set_index("group")
        for g in order_groups(p["group"].unique()):
            pg = p[p["group"] == g]
            dist = d.loc[g, "intra_distance"]
            ax.scatter(pg["x"], pg["y"], s=30, color=group_color(g), edgecolor="#222222", linewidth=0.4,
                       label=f"{g} (n={len(pg)}): mean intra-dist. {dist:.2f}" if np.isfinite(dist)
                       else f"{g} (n={len(pg)})")
            rows.append(_row(name, setting, g, "mean_intra_cluster_distance", dist, n=int(d.loc[g, "n"])))
            for r in pg.itertuples():
                rows.append(_row(name, setting, g, "tsne_x", r.x, seed=r.seed))
                rows.append(_row(name, setting, g, "tsne_y", r.y, seed=r.seed))
        ax.set_title(_title(setting), fontsize=10)
        ax.set_xlabel("t-SNE 1")
        ax.set_ylabel("t-SNE 2")
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, out_dir, name)
    return rows


# ---------------------------------------------------------------- (5) champion bodies

def fig_champion_bodies(data, out_dir, *, groups: Sequence[str] | None = None,
                        name: str = "champion_bodies") -> list[dict]:
    """Every champion body in EvoGym colours: one row per (setting, group), one column per
    run (by seed), titled with seed and final fitness."""
    data = _coopt(as_run_data(data), groups)
    runs = data.runs[data.runs["champion_body"].notna()]
    if runs.empty:
        raise FigureSkipped("no champion bodies")
    lines = []
    for setting in order_settings(runs["setting"].unique()):
        rs = runs[runs["setting"] == setting]
        for g in order_groups(rs["group"].unique()):
            lines.append((setting, g, rs[rs["group"] == g].sort_values(["seed", "run"])))
    ncols = max(len(x[2]) for x in lines)
    fig = new_figure(figsize=(1.15 * ncols + 1.2, 1.35 * len(lines) + 0.5))
    gs = fig.add_gridspec(len(lines), ncols, left=1.2 / (1.15 * ncols + 1.2), right=0.99,
                          top=1 - 0.4 / (1.35 * len(lines) + 0.5), bottom=0.02, hspace=0.45, wspace=0.15)
    rows = []
    for i, (setting, g, rg) in enumerate(lines):
        for j, r in enumerate(rg.itertuples()):
            ax = fig.add_subplot(gs[i, j])
            draw_body(ax, r.champion_body)
            seed_txt = "?" if r.seed is None or (isinstance(r.seed, float) and np.isnan(r.seed)) else int(r.seed)
            ax.set_title(f"s{seed_txt}: {r.final_fitness:.2f}", fontsize=7, pad=2)
            if j == 0:
                title = "\n".join(textwrap.wrap(_title(setting), 15))
                ax.set_ylabel(f"{title}\n{_label(g, 12)}", fontsize=8, rotation=0, ha="right", va="center",
                              labelpad=8)
            rows.append(_row(name, setting, g, "final_fitness", r.final_fitness, seed=r.seed, n=1))
    fig.legend(handles=material_legend_handles(), loc="upper center", ncol=4, fontsize=8, frameon=False)
    _save(fig, out_dir, name)
    return rows


# ---------------------------------------------------------------- (6) retrain comparison

def retrain_columns(learnable: str = "modular", baseline: str = "fixed") -> list[str]:
    """The paper's Figure 5 columns, left to right."""
    return [learnable, f"{learnable} retrained on {learnable} bodies",
            f"{learnable} retrained on {baseline} bodies", baseline]


def fig_retrain(data, out_dir, *, learnable: str = "modular", baseline: str = "fixed", n_boot: int = 1000,
                seed: int = 0, show_ns: bool = False, name: str = "retrain") -> list[dict]:
    """Per setting: learnable co-opt, learnable retrained on its own champions' bodies, learnable
    retrained on the baseline's champions' bodies, baseline co-opt (and, when present, the
    baseline controller on the learnable champions' bodies), with rank-sum marks between the
    pairs the paper discusses: 1-2, 1-3, 3-4, 1-4 (and 5 against 1 and 4)."""
    data = as_run_data(data)
    cols = retrain_columns(learnable, baseline)
    extra = f"{baseline} controller on {learnable} bodies"
    retrain_groups = set(cols[1:3]) | {extra}
    present = data.runs[data.runs["group"].isin(retrain_groups)]
    if present.empty:
        other = sorted(g for g in data.runs["group"].unique() if "retrain" in g or "bodies" in g)
        hint = f" (found {other}: their source controller is unknown)" if other else ""
        raise FigureSkipped(f"no retrain runs ({', '.join(sorted(retrain_groups))}){hint}")
    order = cols + [extra]
    runs = data.runs[data.runs["group"].isin(order) & data.runs["setting"].isin(set(present["setting"]))]
    per = _per_setting_samples(runs, "final_fitness", groups_order=order)
    pairs = [(cols[0], cols[1]), (cols[0], cols[2]), (cols[2], cols[3]), (cols[0], cols[3]),
             (extra, cols[0]), (extra, cols[3])]
    width = 0.95 * max(len(s) for s in per.values()) + 0.8
    return _final_fitness_panels(per, out_dir, name, pairs, (width, 4.0), 2, show_ns, n_boot, seed)


# ---------------------------------------------------------------- (7) transfer matrix

TRANSFER_COLUMNS = ["panel", "controller", "source_controller", "source", "target", "diagonal",
                    "median", "low", "high", "n", "kind"]
TRANSFER_KINDS = ("retrained", "scored")  # kind: a retrain run per cell value / an evaluate table row


def _transfer_runs(runs: pd.DataFrame) -> pd.DataFrame:
    if "source_env" not in runs.columns:
        return runs.iloc[0:0]
    return runs[runs["source_env"].notna() & (runs["source_env"] != runs["env"])]


def _scored_transfers(data: RunData) -> pd.DataFrame:
    t = getattr(data, "transfer_evaluations", None)
    if t is None or t.empty:
        return pd.DataFrame(columns=["controller", "run_controller", "setting", "target_setting", "fitness"])
    return t[t["target_setting"] != t["setting"]]


def has_transfer_data(data) -> bool:
    """Whether any transfer is loaded: a transfer run (its config.json records a source_env) or
    a row of an evaluate-*-on-OTHER.csv table (a champion body scored in another task)."""
    data = as_run_data(data)
    return not _transfer_runs(data.runs).empty or not _scored_transfers(data).empty


has_transfer_runs = has_transfer_data  # the old name (the default-set check below)


def _own_champions(runs: pd.DataFrame, setting: str, controller: str) -> list[float]:
    """Final fitness of the co-optimisation runs of `setting` with `controller` (no transfer runs)."""
    own = runs[(runs["setting"] == setting) & (runs["mode"] == "coopt") & (runs["controller"] == controller)
               & runs["source_env"].isna()]
    return list(own["final_fitness"])


def _same_task_retrains(runs: pd.DataFrame, setting: str, controller: str, source_controller: str) -> list[float]:
    """Final fitness of the retrain runs of `controller` on `source_controller` bodies in their own
    task `setting` (`tvox retrain --from-champions SOURCE` without --env): a retrained panel's
    diagonal, what the off-diagonal transfer runs are compared with."""
    src = runs["source_controller"].fillna("frozen")
    same = runs[(runs["setting"] == setting) & (runs["mode"] == "retrain") & (runs["controller"] == controller)
                & (src == source_controller) & runs["source_env"].isna()]
    return list(same["final_fitness"])


def transfer_cells(data, *, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """The transfer matrix's cells (columns TRANSFER_COLUMNS): per panel, source setting and
    target setting, the median fitness over seeds with a 95% bootstrap CI of the median and n.

    * kind 'retrained', panel '{controller} on {source controller} bodies': retrain runs in the
      target task on the frozen champion bodies (their final best-so-far fitness);
    * kind 'scored', panel '{controller} scored on {run controller} bodies': the champion bodies
      scored once under `controller` in the target task (``fitness`` of the evaluate-*-on-*.csv
      rows in ``data.transfer_evaluations``).

    The diagonal of a retrained panel is the same-task retrain: the runs of the same controller
    retrained on the same champion bodies in their own task (`tvox retrain --from-champions SOURCE`
    without --env), where loaded, else empty; comparing a transfer with it isolates what the task
    change costs. The diagonal of a scored panel is the co-optimisation runs of the source setting
    with the source controller (the champions the bodies came from), where loaded. In a scored panel the
    diagonal is shown only when the scoring controller is the bodies' own (e.g. 'fixed scored
    on fixed bodies'): for 'fixed scored on modular bodies' the matching diagonal would be the
    fixed controller on those bodies in their own task, which is not loaded, and the modular
    co-opt fitness would misstate it, so that diagonal stays empty.
    """
    data = as_run_data(data)
    runs = data.runs
    tr = _transfer_runs(runs)
    panels = []  # (kind, controller, source controller, panel, {(source, target): values})
    for (ctrl, src), t in tr.groupby([tr["controller"], tr["source_controller"].fillna("frozen")], sort=False):
        cells = {}
        for r in t.itertuples():
            cells.setdefault((setting_name(r.source_env, r.size), r.setting), []).append(r.final_fitness)
        for source in {k[0] for k in cells}:
            same = _same_task_retrains(runs, source, ctrl, src)
            if same:
                cells[(source, source)] = same
        panels.append(("retrained", ctrl, src, f"{ctrl} on {src} bodies", cells))
    sc = _scored_transfers(data)
    for (ctrl, src), t in sc.groupby(["controller", "run_controller"], sort=True):
        cells = {}
        for r in t.itertuples():
            cells.setdefault((r.setting, r.target_setting), []).append(r.fitness)
        if ctrl == src:
            for source in {k[0] for k in cells}:
                own = _own_champions(runs, source, src)
                if own:
                    cells[(source, source)] = own
        panels.append(("scored", ctrl, src, f"{ctrl} scored on {src} bodies", cells))
    rows = []
    for kind, ctrl, src, panel, cells in panels:
        for (source, target), vals in cells.items():
            m, lo, hi = S.bootstrap_median_ci(vals, n_boot=n_boot, seed=seed)
            rows.append({"panel": panel, "controller": ctrl, "source_controller": src, "source": source,
                         "target": target, "diagonal": source == target, "median": m, "low": lo, "high": hi,
                         "n": int(np.sum(~np.isnan(np.asarray(vals, dtype=float)))), "kind": kind})
    return pd.DataFrame(rows, columns=TRANSFER_COLUMNS)


def fig_transfer_matrix(data, out_dir, *, n_boot: int = 1000, seed: int = 0,
                        name: str = "transfer_matrix") -> list[dict]:
    """Source task (rows) x target task (columns), one panel per kind (retrained, then scored),
    controller and source controller (see `transfer_cells`): each cell annotated 'median [low,
    high]' (95% bootstrap CI of the median fitness over seeds, n below), coloured by the
    median; the diagonal holds the same-task retrain (retrained panels) or the source runs' own
    champions (scored panels). Also writes ``<name>.csv`` (the cells, TRANSFER_COLUMNS)."""
    data = as_run_data(data)
    cells = transfer_cells(data, n_boot=n_boot, seed=seed)
    if cells.empty:
        raise FigureSkipped("no transfer runs (retrain runs whose config.json records source_env: "
                            "tvox retrain --from-champions RUNS --env OTHER) and no evaluate-*-on-OTHER.csv "
                            "tables (tvox evaluate --from-champions RUNS --env OTHER)")
    order = cells.assign(_k=cells["kind"].map(TRANSFER_KINDS.index))
    panels = list(dict.fromkeys(order.sort_values(["_k", "controller", "source_controller"])["panel"]))
    settings = order_settings(list(cells["source"]) + list(cells["target"]))
    sources = [x for x in settings if x in set(cells["source"])]
    targets = [x for x in settings if x in set(cells["target"])]
    cw, ch = 1.9, 0.9
    fig, axes = _panels(len(panels), panel_size=(cw * len(targets) + 2.6, ch * len(sources) + 1.8), max_cols=2)
    vmin, vmax = float(np.nanmin(cells["median"])), float(np.nanmax(cells["median"]))
    rows = []
    for ax, panel in zip(axes, panels):
        c = cells[cells["panel"] == panel]
        grid = np.full((len(sources), len(targets)), np.nan)
        for r in c.itertuples():
            i, j = sources.index(r.source), targets.index(r.target)
            grid[i, j] = r.median
            txt = f"{r.median:.2f}\n[{r.low:.2f}, {r.high:.2f}]\nn={r.n}"
            ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                    fontweight="bold" if r.diagonal else "normal")
            statistic = "median_final_fitness" if r.kind == "retrained" or r.diagonal else "median_scored_fitness"
            rows.append(_row(name, r.target, panel, statistic, r.median, low=r.low, high=r.high,
                             n=r.n, source=r.source, diagonal=bool(r.diagonal), kind=r.kind))
        im = ax.imshow(np.ma.masked_invalid(grid), cmap="YlGnBu", vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1,
                       aspect="auto", alpha=0.6)
        ax.set_xticks(range(len(targets)))
        ax.set_xticklabels(["\n".join(textwrap.wrap(_title(t), 14)) for t in targets], fontsize=7)
        ax.set_yticks(range(len(sources)))
        ax.set_yticklabels(["\n".join(textwrap.wrap(_title(t), 14)) for t in sources], fontsize=7)
        ax.set_xlabel("target task")
        ax.set_ylabel("source task (bodies evolved on)")
        ax.set_title(panel, fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.05, pad=0.02, label="median fitness")
    fig.tight_layout()
    _save(fig, out_dir, name)
    cells.to_csv(Path(out_dir) / f"{name}.csv", index=False)
    return rows


# ---------------------------------------------------------------- (8) MAP-Elites archives

def _map_elites_runs(data: RunData) -> pd.DataFrame:
    runs = data.runs
    return runs[runs["group"].map(lambda g: (algorithm_group(g) or ("", ""))[1] == "map-elites")]


def has_archive_runs(data) -> bool:
    """Whether any MAP-Elites run is loaded (the archive heat map is drawn then)."""
    return not _map_elites_runs(as_run_data(data)).empty


def fig_archive_heatmap(data, out_dir, *, name: str = "archive_heatmap") -> list[dict]:
    """The final MAP-Elites archives: one panel per setting and controller, each cell the best
    elite fitness over the group's seeds (blank: no seed filled it), over the archive's
    descriptors (`evo.strategies.map_elites`: voxel count x actuator fraction); the title gives
    the mean coverage over seeds. Read from each run's last checkpoint (the archive's elites)."""
    from ..evo.storage import RunDir
    from ..evo.strategies.map_elites import ACTUATOR_BINS, Params, descriptors, new_archive

    data = as_run_data(data)
    runs = _map_elites_runs(data)
    if runs.empty:
        raise FigureSkipped("no map-elites runs loaded")
    panels = [(s, g) for s in order_settings(runs["setting"].unique())
              for g in order_groups(runs.loc[runs["setting"] == s, "group"].unique())]
    fig, axes = _panels(len(panels), panel_size=(5.0, 3.6), max_cols=3)
    rows = []
    for ax, (setting, group) in zip(axes, panels):
        rg = runs[(runs["setting"] == setting) & (runs["group"] == group)]
        size = int(rg["size"].iloc[0])
        params = Params(population=1, size=size, n_params=0)
        best = np.full(params.dims, -np.inf)
        coverage = []
        for path in rg["path"]:
            state = RunDir(path).load_checkpoint()
            if state is None:
                continue
            archive = new_archive(params)
            cells = archive.index_of(descriptors(state.bodies))
            grid = np.unravel_index(cells, params.dims)
            np.maximum.at(best, grid, state.fitness)
            coverage.append(len(set(cells.tolist())) / archive.cells)
        shown = np.ma.masked_invalid(np.where(np.isfinite(best), best, np.nan))
        lo_v, hi_v = params.ranges[1]
        im = ax.imshow(shown, origin="lower", aspect="auto", cmap="viridis",
                       extent=(lo_v, hi_v, 0.0, 1.0))
        fig.colorbar(im, ax=ax, label="best elite fitness")
        ax.set_xlabel("voxel count")
        ax.set_ylabel(f"actuator fraction ({ACTUATOR_BINS} bins)")
        controller = algorithm_group(group)[0]
        mean_cov = float(np.mean(coverage)) if coverage else float("nan")
        ax.set_title(f"{_title(setting)}\n{controller} controller, MAP-Elites archive "
                     f"({len(coverage)} seeds, coverage {mean_cov:.0%})", fontsize=9)
        rows.append(_row(name, setting, group, "archive_coverage", mean_cov, n=len(coverage)))
        rows.append(_row(name, setting, group, "archive_best_fitness",
                         float(best[np.isfinite(best)].max()) if np.isfinite(best).any() else None, n=len(coverage)))
    fig.tight_layout()
    _save(fig, out_dir, name)
    return rows


# ---------------------------------------------------------------- everything

FIGURES = {
    "fitness_over_time": fig_fitness_over_time,
    "diversity_over_time": fig_diversity_over_time,
    "final_fitness": fig_final_fitness,
    "generations_to_85": fig_generations_to_85,
    "tsne": fig_tsne,
    "champion_bodies": fig_champion_bodies,
    "retrain": fig_retrain,
    "transfer_matrix": fig_transfer_matrix,
    "archive_heatmap": fig_archive_heatmap,
}
_TAKES_BOOT = {"fitness_over_time", "diversity_over_time", "final_fitness", "generations_to_85", "retrain",
               "transfer_matrix"}
_TAKES_SEED = {"fitness_over_time", "diversity_over_time", "final_fitness", "generations_to_85", "tsne",
               "retrain", "transfer_matrix"}
_ONLY_WITH_DATA = {"transfer_matrix": has_transfer_runs, "archive_heatmap": has_archive_runs}  # in the default set only when its data exists


def summary_frame(rows: list[dict]) -> pd.DataFrame:
    """Rows as a DataFrame with the SUMMARY_COLUMNS first (extra keys kept after them)."""
    df = pd.DataFrame(rows)
    for c in SUMMARY_COLUMNS:
        if c not in df.columns:
            df[c] = None
    return df[SUMMARY_COLUMNS + [c for c in df.columns if c not in SUMMARY_COLUMNS]]


def make_all_figures(paths, out_dir, *, figures: Sequence[str] | None = None, n_boot: int = 1000,
                     seed: int = 0) -> dict:
    """Load runs (paths, or a RunData) and write every figure their data allows, plus
    ``summary.csv``, under `out_dir`.

    `figures` None draws every figure, except transfer_matrix when no transfer (run or
    evaluate-*-on-*.csv table) is loaded (asked for by name, it is then recorded as skipped with
    the reason).

    A landscape directory among the paths gets its own figures in OUT/landscape-{name}/ (as
    `tvox landscape` draws them); a `tvox ppo` directory is left out with a warning naming its kind.

    Returns {'files': {figure: [png, pdf]}, 'skipped': {figure: reason}, 'summary': path of
    summary.csv, 'runs': path of runs.csv (one row per run, see `runs_table`), 'n_runs':
    number of runs loaded}. Raises ValueError when no run is found.
    """
    from .runs import OTHER_KIND_NAMES, discover_other_runs

    other = paths.other_runs if isinstance(paths, RunData) else discover_other_runs(paths)
    out_dir = Path(out_dir)
    landscape_files = {}
    for path, kind in zip(other["path"], other["kind"]):
        if kind == "landscape":  # its own figures (tvox landscape draws the same), in a folder of its own
            from .landscape import make_landscape_figures

            made = make_landscape_figures(path, out_dir / f"landscape-{Path(path).name}")
            landscape_files[f"landscape-{Path(path).name}"] = list(made["files"])
        else:
            log.warning("left out %s: a %s, not an evolution run (tvox render and tvox view show it)", path,
                        OTHER_KIND_NAMES.get(kind, kind))
    try:
        data = as_run_data(paths)
    except ValueError:
        if landscape_files:
            return {"files": landscape_files, "skipped": {}, "summary": None, "runs": None, "n_runs": 0}
        raise
    out_dir.mkdir(parents=True, exist_ok=True)
    if figures is None:
        names = [n for n in FIGURES if n not in _ONLY_WITH_DATA or _ONLY_WITH_DATA[n](data)]
        for n in sorted(set(FIGURES) - set(names)):
            log.info("figure %s not drawn: no runs for it (ask for it by name to see why)", n)
    else:
        names = list(figures)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure(s) {unknown}: expected some of {', '.join(FIGURES)}")
    files, skipped, rows = {}, {}, []
    for n in names:
        kw = {}
        if n in _TAKES_BOOT:
            kw["n_boot"] = n_boot
        if n in _TAKES_SEED:
            kw["seed"] = seed
        try:
            rows += FIGURES[n](data, out_dir, **kw)
        except FigureSkipped as exc:
            log.warning("skipped %s: %s", n, exc)  # the one place the note is printed (tvox figures too)
            skipped[n] = str(exc)
            continue
        files[n] = [out_dir / f"{n}.png", out_dir / f"{n}.pdf"]
    summary = out_dir / "summary.csv"
    summary_frame(rows).to_csv(summary, index=False)
    runs_table(data).to_csv(out_dir / "runs.csv", index=False)
    files.update(landscape_files)
    return {"files": files, "skipped": skipped, "summary": summary, "runs": out_dir / "runs.csv",
            "n_runs": len(data)}


def runs_table(data) -> pd.DataFrame:
    """One row per run (bodies as JSON lists, paths as strings) with its generations to 85%."""
    data = as_run_data(data)
    t = data.runs.copy()
    t["champion_body"] = t["champion_body"].map(lambda b: None if b is None else json.dumps(np.asarray(b).tolist()))
    t["path"] = t["path"].map(str)
    g85 = S.generations_to_85(data.history)[["run", "generation_to_85"]]
    return t.merge(g85, on="run", how="left")


__all__ = [
    "FigureSkipped", "fig_fitness_over_time", "fig_diversity_over_time", "fig_final_fitness",
    "fig_generations_to_85", "fig_tsne",
    "fig_champion_bodies", "fig_retrain", "fig_transfer_matrix", "transfer_cells", "has_transfer_runs",
    "has_transfer_data", "TRANSFER_COLUMNS", "TRANSFER_KINDS", "make_all_figures", "retrain_columns", "summary_frame",
    "runs_table", "FIGURES", "SUMMARY_COLUMNS", "GROUP_COLORS", "group_color",
    "fig_archive_heatmap", "has_archive_runs", "algorithm_group", "coopt_groups",
]
