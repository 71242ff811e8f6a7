"""Analysis of run directories: loading, statistics, the paper's figures, behaviour rendering.

Pure library (no CLI): ``runs`` (discover and load run directories), ``stats`` (bootstrap
CIs, rank-sum tests, time to 85%, t-SNE), ``figures`` (PNG + PDF figures and summary.csv;
fitness and morphological diversity over time and the cross-task transfer matrix among them), and ``render`` (robot drawing,
timelapses, GIFs). Run directories are read through `taichi_vox.evo.storage.RunDir`.
Fitness is always the stored, +5-shifted fitness.
"""
from .figures import (
    FigureSkipped,
    fig_champion_bodies,
    fig_diversity_over_time,
    fig_final_fitness,
    fig_fitness_over_time,
    fig_generations_to_85,
    fig_retrain,
    fig_transfer_matrix,
    fig_tsne,
    make_all_figures,
)
from .runs import RunData, discover_runs, group_label, load_runs
from .stats import (
    best_so_far,
    bootstrap_ci,
    generations_to_85,
    generations_to_fraction,
    intra_cluster_distances,
    mean_curves,
    one_hot_bodies,
    pairwise_ranksums,
    ranksum_test,
    significance_mark,
    tsne_bodies,
    tsne_embedding,
)

__all__ = [
    "RunData", "discover_runs", "load_runs", "group_label",
    "best_so_far", "bootstrap_ci", "mean_curves", "significance_mark", "ranksum_test",
    "pairwise_ranksums", "generations_to_fraction", "generations_to_85", "one_hot_bodies",
    "tsne_embedding", "intra_cluster_distances", "tsne_bodies",
    "FigureSkipped", "fig_fitness_over_time", "fig_diversity_over_time", "fig_final_fitness",
    "fig_generations_to_85", "fig_tsne", "fig_champion_bodies", "fig_retrain", "fig_transfer_matrix", "make_all_figures",
]
