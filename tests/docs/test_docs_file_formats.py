"""The file-format reference names every key and column that the storage modules define, so a
new column or config key without its line in docs/reference/file-formats.md fails here."""
from __future__ import annotations

import dataclasses

from docs_site import DOCS
from taichi_vox.evo import storage as evo_storage
from taichi_vox.evo.config import EvolutionConfig
from taichi_vox.learn import storage as ppo_storage

PAGE = DOCS / "reference" / "file-formats.md"
# config.json keys that run_config_of adds beside EvolutionConfig's fields (less `seeds`)
ADDED_CONFIG_KEYS = ("seed", "body", "n_params", "taichi_vox_version", "format", "source_controller", "group")


def _documented(names) -> list[str]:
    text = PAGE.read_text(encoding="utf-8")
    return [n for n in names if f"`{n}`" not in text]


def test_run_config_keys_are_documented():
    keys = [f.name for f in dataclasses.fields(EvolutionConfig) if f.name != "seeds"] + list(ADDED_CONFIG_KEYS)
    assert not _documented(keys)


def test_history_and_checkpoint_columns_are_documented():
    names = [*evo_storage.ALL_HISTORY_COLUMNS, *evo_storage.CHECKPOINT_FILES, evo_storage.STRATEGY_FILE,
             *evo_storage.LANDSCAPE_COLUMNS, *ppo_storage.HISTORY_COLUMNS]
    assert not _documented(names)


def test_the_check_finds_a_missing_name():
    assert _documented(["best_fitness", "no_such_column"]) == ["no_such_column"]
