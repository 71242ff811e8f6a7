"""Stage 4 of `tvox grid`: everything drawn from a finished grid, in one place.

`report` (report.md, the headline claims) and `view` (the browser page, which shows the same
claims) both sit below this module; neither imports the other's module back.
"""
from __future__ import annotations

from pathlib import Path


def grid_figures_and_report(grid_dir) -> Path:
    """The figures of GRID_DIR/coopt (and retrain/) under figures/, then report.md and, beside
    it, the browser page view.html (`view.write_view`: champions re-simulated on each run's own
    arch). Returns the path of report.md."""
    from .figures import make_all_figures
    from .report import write_report
    from .view import VIEW_NAME, write_view

    grid_dir = Path(grid_dir)
    sources = [grid_dir / "coopt"] + ([grid_dir / "retrain"] if (grid_dir / "retrain").exists() else [])
    make_all_figures(sources, grid_dir / "figures")
    report = write_report(grid_dir, grid_dir / "figures")
    write_view([grid_dir], grid_dir / VIEW_NAME)
    return report


__all__ = ["grid_figures_and_report"]
