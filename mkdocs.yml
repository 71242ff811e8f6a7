# The documentation site: `pip install -e ".[docs]"`, then `mkdocs build --strict` (writes site/)
# or `mkdocs serve`. The built site works from a file:// path: Material's offline plugin, no web
# fonts, no repository widget, and every asset in site/. tests/docs/ builds it and checks it.
site_name: taichi_vox
site_description: Batched, EvoGym-faithful 2D voxel soft robots in Taichi, with AFPO brain-body co-optimisation
docs_dir: docs
site_dir: site
use_directory_urls: false  # file:// has no index.html lookup for a directory
strict: true
exclude_docs: |
  hooks/

theme:
  name: material
  font: false  # no Google Fonts request: the system's fonts
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - content.tabs.link
  palette:
    scheme: default
    primary: indigo

plugins:
  # Search works from file:// too: Material's offline plugin inlines the index, and its search
  # worker runs through docs/javascripts/file-worker.js (the plugin's own polyfill would come from
  # a CDN; docs/hooks/offline.py takes that out).
  - search
  - offline
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]

extra:
  polyfills:
    - javascripts/file-worker.js

hooks:
  - docs/hooks/figures.py
  - docs/hooks/offline.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.tabbed:
      alternate_style: true
  - mkdocs-click

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Coming from EvoGym: coming-from-evogym.md
  - Tutorials:
      - tutorials/index.md
      - The paper's experiment, end to end: tutorials/paper-experiment.md
      - A custom task: tutorials/custom-task.md
      - Gymnasium and stable-baselines3: tutorials/gymnasium-sb3.md
      - Batched PPO: tutorials/batched-ppo.md
      - Search strategies and the landscape: tutorials/search-strategies.md
      - The browser view: tutorials/browser-view.md
      - A Ray cluster: tutorials/ray-cluster.md
  - How-to guides:
      - how-to/index.md
      - The commands at a glance: how-to/commands.md
      - A tour of the Python API: how-to/python-api.md
      - Worlds, objects and physics constants: how-to/worlds-and-physics.md
      - EvoGym's tasks through gymnasium: how-to/gymnasium-tasks.md
      - PPO controllers: how-to/ppo-controllers.md
      - The morphology landscape: how-to/landscape.md
      - The browser view in detail: how-to/browser-view.md
      - The full grid: how-to/full-grid.md
      - When something goes wrong: how-to/faults.md
  - Concepts:
      - concepts/index.md
      - How the kernel batches instances: concepts/batching.md
      - Determinism and the backends: concepts/determinism.md
      - Parity with EvoGym: concepts/parity.md
      - Run directories and resume: concepts/run-directories.md
      - Diversity over time: concepts/diversity.md
      - Search strategies: concepts/search-strategies.md
  - Results:
      - results/index.md
      - The paper at a CPU budget: results/paper.md
      - Parity: results/parity.md
      - Throughput: results/throughput.md
      - Gymnasium throughput: results/gym.md
      - EvoGym tasks: results/tasks.md
      - PPO: results/ppo.md
      - Search strategies: results/strategies.md
      - Dated notes:
          - notes/results-mini.md
          - notes/mini-report.md
          - notes/throughput-cpu.md
          - notes/results-gym.md
          - notes/results-tasks.md
          - notes/tasks-report.md
          - notes/results-ppo.md
          - notes/results-strategies.md
  - Reference:
      - reference/index.md
      - CLI: reference/cli.md
      - Python API: reference/api.md
      - File formats: reference/file-formats.md
      - Package layout: reference/layout.md
