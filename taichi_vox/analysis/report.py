"""`report.md`: the headline table of a grid, the paper's claims, marked reproduced or not,
when the populations' bodies collapsed and, when several search strategies ran, a table by algorithm."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import stats as S
from ..evo.settings import is_paper_setting, setting_label
from ..evo.storage import read_table
from .runs import as_run_data, order_groups, order_settings

PAPER_FIXED_ON_MODULAR = {"W5": 4.88, "W7": 6.31, "B5": 2.64, "B7": 2.47}
RETRAIN_ON_FIXED = "modular retrained on fixed bodies"
RETRAIN_ON_MODULAR = "modular retrained on modular bodies"


def _fmt(x, digits=3) -> str:
    return "–" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{digits}f}"


def _p(p) -> str:
    if p is None or not np.isfinite(p):
        return "–"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def _is_paper(setting) -> bool:
    try:
        return is_paper_setting(setting)
    except ValueError:  # a setting this version cannot name: not one of the paper's
        return False


def paper_fitness_formula() -> str:
    """The paper's R as `evaluate` computes it, from the constants it uses (so the text cannot drift)."""
    from ..envs.constants import GOAL_BONUS, UNSTABLE_PENALTY
    from ..evaluation import DECISION_COST, FITNESS_SHIFT

    return (f"Δx + {GOAL_BONUS:g}·goal − {UNSTABLE_PENALTY:g}·unstable − {DECISION_COST:g}·decisions "
            f"+ {FITNESS_SHIFT:g}")


def headline(data, fixed_on_modular: pd.DataFrame | None = None, seed: int = 0) -> tuple[pd.DataFrame, list[dict]]:
    """Per-setting numbers and the claims checked on them.

    Returns (table, claims): table has one row per setting; claims one dict per claim and
    setting with keys claim, setting, holds (True/False/None when data is missing), detail.
    """
    data = as_run_data(data)
    runs = data.runs
    g85 = S.generations_to_85(data.history)
    points, dists = S.tsne_bodies(runs, groups=["fixed", "modular"], seed=seed) if len(runs) else (None, None)
    rows, claims = [], []
    for setting in order_settings(runs["setting"].unique()):
        r = runs[runs["setting"] == setting]

        def final(group):
            return r.loc[r["group"] == group, "final_fitness"].to_numpy(dtype=float)

        fixed, modular = final("fixed"), final("modular")
        on_fixed, on_modular = final(RETRAIN_ON_FIXED), final(RETRAIN_ON_MODULAR)
        row = {"setting": setting, "n_fixed": len(fixed), "n_modular": len(modular),
               "fixed_mean": np.mean(fixed) if len(fixed) else np.nan,
               "modular_mean": np.mean(modular) if len(modular) else np.nan,
               "retrain_on_fixed_mean": np.mean(on_fixed) if len(on_fixed) else np.nan,
               "retrain_on_modular_mean": np.mean(on_modular) if len(on_modular) else np.nan}
        p_final = S.ranksum_test(fixed, modular)[1] if len(fixed) and len(modular) else np.nan
        g = g85[g85["setting"] == setting]
        gf = g.loc[g["group"] == "fixed", "generation_to_85"].dropna().to_numpy(float)
        gm = g.loc[g["group"] == "modular", "generation_to_85"].dropna().to_numpy(float)
        p_g85 = S.ranksum_test(gf, gm)[1] if len(gf) and len(gm) else np.nan
        p_rf = S.ranksum_test(on_fixed, modular)[1] if len(on_fixed) and len(modular) else np.nan
        p_rm = S.ranksum_test(on_modular, modular)[1] if len(on_modular) and len(modular) else np.nan
        row.update(p_fixed_vs_modular=p_final, fixed_g85_median=np.median(gf) if len(gf) else np.nan,
                   modular_g85_median=np.median(gm) if len(gm) else np.nan, p_g85=p_g85,
                   p_retrain_on_fixed_vs_modular=p_rf, p_retrain_on_modular_vs_modular=p_rm)
        if dists is not None and len(dists):
            d = dists[dists["setting"] == setting].set_index("group")["intra_distance"]
            row["tsne_intra_fixed"] = float(d.get("fixed", np.nan))
            row["tsne_intra_modular"] = float(d.get("modular", np.nan))
        if fixed_on_modular is not None and len(fixed_on_modular):
            f = fixed_on_modular[fixed_on_modular["setting"] == setting]["fitness"]
            row["fixed_on_modular_mean"] = float(f.mean()) if len(f) else np.nan
        row["paper_fixed_on_modular_mean"] = PAPER_FIXED_ON_MODULAR.get(setting, np.nan)
        rows.append(row)

        def claim(name, holds, detail):
            claims.append({"claim": name, "setting": setting, "holds": holds, "detail": detail,
                           "paper_setting": _is_paper(setting)})

        have = len(fixed) and len(modular)
        claim("fixed > modular in final fitness (P < 0.005)",
              bool(have and row["fixed_mean"] > row["modular_mean"] and p_final < 0.005) if have else None,
              f"means {_fmt(row['fixed_mean'])} vs {_fmt(row['modular_mean'])}, P = {_p(p_final)}")
        have = len(gf) and len(gm)
        claim("fixed reaches 85% of its final fitness sooner (P < 0.05)",
              bool(have and np.median(gf) < np.median(gm) and p_g85 < 0.05) if have else None,
              f"median generations {_fmt(row['fixed_g85_median'], 0)} vs {_fmt(row['modular_g85_median'], 0)}, "
              f"P = {_p(p_g85)}")
        have = len(on_fixed) and len(modular)
        claim("modular retrained on fixed-champion bodies > modular co-optimisation (P < 0.05)",
              bool(have and np.mean(on_fixed) > np.mean(modular) and p_rf < 0.05) if have else None,
              f"means {_fmt(row['retrain_on_fixed_mean'])} vs {_fmt(row['modular_mean'])}, P = {_p(p_rf)}")
        have = len(on_modular) and len(modular)
        claim("modular retrained on its own bodies ≈ modular co-optimisation (P ≥ 0.05)",
              bool(have and p_rm >= 0.05) if have else None,
              f"means {_fmt(row['retrain_on_modular_mean'])} vs {_fmt(row['modular_mean'])}, P = {_p(p_rm)}")
        tf, tm = row.get("tsne_intra_fixed", np.nan), row.get("tsne_intra_modular", np.nan)
        claim("fixed champions cluster more tightly in t-SNE",
              bool(tf < tm) if np.isfinite(tf) and np.isfinite(tm) else None,
              f"mean intra-cluster distance {_fmt(tf, 2)} (fixed) vs {_fmt(tm, 2)} (modular)")
    return pd.DataFrame(rows), claims


COLLAPSE_FRACTION = 0.5  # a population "collapsed" once its mean pairwise Hamming is half its initial value


def diversity_table(data, fraction: float = COLLAPSE_FRACTION) -> pd.DataFrame:
    """Per setting and co-optimisation group: the population's morphological diversity at the
    start and the end (means over seeds), when it collapsed (`stats.diversity_collapse` of the
    mean pairwise Hamming distance) and rank-sum P-values of fixed vs modular on the final
    Hamming distance and on the collapse generation (a run that never collapsed ranks after
    every one that did). Empty when no run recorded diversity."""
    data = as_run_data(data)
    h = data.history
    if "mean_hamming" not in h.columns or "mode" not in h.columns:
        return pd.DataFrame()
    h = h[(h["mode"] == "coopt") & h["mean_hamming"].notna()]
    col = S.diversity_collapse(h, "mean_hamming", fraction)
    last = h.sort_values("generation").groupby("run").tail(1).set_index("run")
    rows = []
    for setting in order_settings(col["setting"].unique()):
        c = col[col["setting"] == setting]
        per_group = {}
        for group in [g for g in ("fixed", "modular", "global") if g in set(c["group"])]:
            cg = c[c["group"] == group]
            lg = last.loc[cg["run"]]
            collapsed = cg["collapse_generation"].dropna()
            per_group[group] = cg
            rows.append({"setting": setting, "group": group, "n": len(cg),
                         "hamming_initial": cg["initial"].mean(), "hamming_final": cg["final"].mean(),
                         "distinct_final": lg["distinct_bodies"].mean(), "entropy_final": lg["material_entropy"].mean(),
                         "n_collapsed": len(collapsed),
                         "collapse_median": float(np.median(collapsed)) if len(collapsed) else np.nan,
                         "last_generation": int(cg["last_generation"].max())})
        if "fixed" in per_group and "modular" in per_group:
            f, m = per_group["fixed"], per_group["modular"]
            p_final = S.ranksum_test(f["final"], m["final"])[1]
            p_collapse = S.ranksum_test(f["collapse_rank_value"], m["collapse_rank_value"])[1]
            for r in rows:
                if r["setting"] == setting and r["group"] in ("fixed", "modular"):
                    r.update(p_final_fixed_vs_modular=p_final, p_collapse_fixed_vs_modular=p_collapse)
    return pd.DataFrame(rows)


def _diversity_lines(data) -> list[str]:
    table = diversity_table(data)
    if table.empty:
        return []
    lines = ["", "## Morphological diversity", "",
             "Co-optimisation populations (the survivors of each generation): mean pairwise Hamming",
             "distance of bodies (fraction of cells that differ), distinct bodies and material entropy per cell,",
             "means over seeds; 'collapse' is the first generation at which the mean Hamming distance is at or",
             f"below {COLLAPSE_FRACTION:g} x its generation-0 value (median over the runs that collapsed). P: two-sided",
             "rank-sum tests, fixed vs modular, of the final Hamming distance and of the collapse generation",
             "(runs that never collapsed rank last).", "",
             "| setting | controller | n | Hamming gen. 0 → last | distinct bodies (last) | entropy (last) "
             "| collapsed | collapse generation | P final Hamming | P collapse |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        lines.append(
            f"| {r['setting']} | {r['group']} | {r['n']} | {_fmt(r['hamming_initial'])} → {_fmt(r['hamming_final'])} "
            f"| {_fmt(r['distinct_final'], 1)} | {_fmt(r['entropy_final'])} | {r['n_collapsed']}/{r['n']} "
            f"| {_fmt(r['collapse_median'], 0)} | {_p(r.get('p_final_fixed_vs_modular', np.nan))} "
            f"| {_p(r.get('p_collapse_fixed_vs_modular', np.nan))} |")
    return lines


def strategies_table(data) -> pd.DataFrame:
    """Per setting and co-optimisation group, when runs of more than one search strategy are
    loaded: the algorithm, the final fitness (mean and median over seeds), the rank-sum P-value
    against the same controller's AFPO runs, the final mean pairwise Hamming distance and, for
    MAP-Elites, the final archive coverage and QD score (means over seeds). Empty otherwise."""
    from .figures import algorithm_group, coopt_groups

    data = as_run_data(data)
    runs = data.runs[data.runs["mode"] == "coopt"]
    if not any(algorithm_group(g) for g in runs["group"].unique()):
        return pd.DataFrame()
    last = data.history.sort_values("generation").groupby("run").tail(1).set_index("run")
    rows = []
    for setting in order_settings(runs["setting"].unique()):
        r = runs[runs["setting"] == setting]
        for group in coopt_groups(order_groups(r["group"].unique())):
            controller, algorithm = algorithm_group(group) or (group, "afpo")
            f = r.loc[r["group"] == group, "final_fitness"].to_numpy(float)
            base = r.loc[r["group"] == controller, "final_fitness"].to_numpy(float)
            lg = last.loc[last.index.intersection(r.loc[r["group"] == group, "run"])]
            row = {"setting": setting, "controller": controller, "algorithm": algorithm, "n": len(f),
                   "final_mean": float(np.mean(f)) if len(f) else np.nan,
                   "final_median": float(np.median(f)) if len(f) else np.nan,
                   "p_vs_afpo": (S.ranksum_test(f, base)[1] if algorithm != "afpo" and len(f) and len(base)
                                 else np.nan),
                   "hamming_final": float(lg["mean_hamming"].mean()) if "mean_hamming" in lg else np.nan}
            for col in ("archive_coverage", "qd_score"):
                row[col] = float(lg[col].mean()) if col in lg and lg[col].notna().any() else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _strategy_lines(data) -> list[str]:
    table = strategies_table(data)
    if table.empty:
        return []
    lines = ["", "## Search strategies", "",
             "Co-optimisation by each search strategy (`tvox evolve --algorithm`, `tvox grid --algorithms`):",
             "final fitness over seeds, P: two-sided rank-sum test against the same controller's AFPO runs;",
             "Hamming: the final mean pairwise Hamming distance of the kept bodies (AFPO, innovation protection,",
             "GA: the population; MAP-Elites: the archive's elites); coverage and QD score: MAP-Elites' final",
             "archive (means over seeds).", "",
             "| setting | controller | algorithm | n | final fitness mean / median | P vs afpo | Hamming (last) "
             "| archive coverage | QD score |",
             "|---|---|---|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        lines.append(
            f"| {r['setting']} | {r['controller']} | {r['algorithm']} | {r['n']} | {_fmt(r['final_mean'])} / "
            f"{_fmt(r['final_median'])} | {_p(r['p_vs_afpo'])} | {_fmt(r['hamming_final'])} "
            f"| {_fmt(r['archive_coverage'])} | {_fmt(r['qd_score'], 1)} |")
    return lines


def write_report(grid_dir, figures_dir=None, title: str = "taichi_vox grid report") -> Path:
    """Write GRID_DIR/report.md from the runs below it (and evaluate/*.csv when present)."""
    grid_dir = Path(grid_dir)
    figures_dir = Path(figures_dir) if figures_dir else grid_dir / "figures"
    data = as_run_data([grid_dir])
    fom_path = grid_dir / "evaluate" / "fixed-on-modular.csv"
    fom = read_table(fom_path) if fom_path.exists() else None
    table, claims = headline(data, fom)
    settings = list(table["setting"]) if len(table) else []
    paper = [s for s in settings if _is_paper(s)]
    tasks = [s for s in settings if s not in paper]
    lines = [f"# {title}", "", f"Runs loaded: {len(data.runs)} (from `{grid_dir}`).", "",
             "## Settings", ""]
    lines += [f"- {s}: {setting_label(s)}" + ("" if s in paper else " (EvoGym task; fitness: the task's episode return)")
              for s in settings]
    fitness = []
    if paper:
        fitness.append(f"the paper's shifted fitness R = {paper_fitness_formula()} (a decision every 5 env "
                       "steps), on " + ", ".join(paper))
    if tasks:
        fitness.append("the task's episode return (the sum of its rewards) on " + ", ".join(tasks))
    lines += ["", "## Headline table", "",
              f"Final fitness is each run's best fitness ({'; '.join(fitness) or 'no runs'}),",
              "averaged over seeds; P-values are two-sided Wilcoxon rank-sum tests.", "",
             "| setting | fixed | modular | P | retrained on fixed | P vs modular | retrained on modular | P vs modular "
             "| gen. to 85 % fixed / modular | P | fixed on modular champions (paper) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        lines.append(
            f"| {r['setting']} | {_fmt(r['fixed_mean'])} | {_fmt(r['modular_mean'])} | {_p(r['p_fixed_vs_modular'])} "
            f"| {_fmt(r['retrain_on_fixed_mean'])} | {_p(r['p_retrain_on_fixed_vs_modular'])} "
            f"| {_fmt(r['retrain_on_modular_mean'])} | {_p(r['p_retrain_on_modular_vs_modular'])} "
            f"| {_fmt(r['fixed_g85_median'], 0)} / {_fmt(r['modular_g85_median'], 0)} | {_p(r['p_g85'])} "
            f"| {_fmt(r.get('fixed_on_modular_mean', np.nan))} ({_fmt(r['paper_fixed_on_modular_mean'], 2)}) |")
    marks = {True: "yes", False: "**no**", None: "no data"}
    paper_claims = [c for c in claims if c["paper_setting"]]
    task_claims = [c for c in claims if not c["paper_setting"]]
    if paper_claims or not task_claims:
        lines += ["", "## The paper's claims", "", "| claim | setting | reproduced | numbers |", "|---|---|---|---|"]
        for c in paper_claims:
            lines.append(f"| {c['claim']} | {c['setting']} | {marks[c['holds']]} | {c['detail']} |")
    if task_claims:
        lines += ["", "## The paper's claims on EvoGym tasks", "",
                  "The paper made these claims, and chose their thresholds (P < 0.005, P < 0.05, 85 %), for its",
                  "walker and bridge settings only; here the same tests, with the paper's thresholds, are applied",
                  "to task settings, whose fitness is the task's episode return. A 'yes' says the paper's claim",
                  "holds on that task at this budget, not that the paper's result was reproduced.", "",
                  "| claim | setting | holds (paper's threshold) | numbers |", "|---|---|---|---|"]
        for c in task_claims:
            lines.append(f"| {c['claim']} | {c['setting']} | {marks[c['holds']]} | {c['detail']} |")
    lines += _diversity_lines(data)
    lines += _strategy_lines(data)
    figs = sorted(p.name for p in figures_dir.glob("*.png")) if figures_dir.exists() else []
    if figs:
        lines += ["", "## Figures", ""]
        rel = figures_dir.relative_to(grid_dir) if figures_dir.is_relative_to(grid_dir) else figures_dir
        lines += [f"![{f}]({rel}/{f})" for f in figs]
    out = grid_dir / "report.md"
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out)
    table.to_csv(grid_dir / "report_table.csv", index=False)
    return out
