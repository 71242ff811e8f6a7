"""mkdocs hook: the repository's figures/ appear in the site as docs/figures/.

The figures are written by `tvox figures` and the benches into figures/ at the repository's root
(README.md shows them from there); the site's pages link to them as `figures/...` relative to
docs/, without a second copy in the repository.
"""
from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File

IMAGE_SUFFIXES = {".png", ".gif", ".svg", ".jpg"}


def on_files(files, config):
    root = Path(config.config_file_path).parent
    for path in sorted((root / "figures").rglob("*")):
        if path.suffix.lower() in IMAGE_SUFFIXES and path.is_file():
            files.append(File(path.relative_to(root).as_posix(), src_dir=str(root), dest_dir=config.site_dir,
                              use_directory_urls=config.use_directory_urls))
    return files
