# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (or `mkdocs build
# --strict`, which tests/docs/test_site.py runs). Pages are Markdown under docs/; the reference
# pages docs/reference/cli.md and config.md are generated (python docs/gen_reference.py), the
# results pages' study sections by `ndclf study CONFIG --report-only --docs docs/results`.
site_name: ndclf
site_description: Reinforcement learning shaped by Decomposed Control Lyapunov Functions
docs_dir: docs
site_dir: site
use_directory_urls: false
strict: true
exclude_docs: |
  /screenshots/
  *.py
  /results/*.json
  /results/drone_ppo_reach_screen/
  /results/drone_task_explore/
  /results/high_order_4d/
hooks:
  - docs/hooks.py
theme:
  name: material
  font: false          # no Google Fonts: the site loads nothing from the network
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default
validation:            # every kind of bad link is a warning, and --strict makes it an error
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # the docstrings document pairs as `lo, hi: ...` and leave types to the signature
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
              warnings: false
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Your own system, to a shaped env: tutorials/own-system.md
      - "Your own system: the checklist": own-system.md
      - The shaped env with Stable-Baselines3 and TorchRL: tutorials/libraries.md
      - A study of your own: tutorials/study.md
  - Concepts: concepts/index.md
  - How-to:
      - Pick a potential: howto/pick-potential.md
      - Set β: howto/beta.md
      - Tune a baseline fairly: howto/baseline.md
      - Read a run folder: howto/run-folder.md
      - Scale a study on Ray: howto/ray.md
      - Reproduce a committed row: howto/reproduce.md
  - Results:
      - results/index.md
      - Dubins car:
          - results/dubins/index.md
          - Study table and plots: results/dubins/study.md
      - Drone:
          - results/drone/index.md
          - Study table and plots: results/drone/study.md
      - Lunar Lander:
          - results/lunar_lander/index.md
          - Study table and plots: results/lunar_lander/study.md
      - Potentials that save data: results/potentials.md
      - Solver, fit, controller and benchmarks: results/benchmarks.md
  - Robustness: robustness.md
  - Reference:
      - Command line: reference/cli.md
      - Configuration: reference/config.md
      - Python API: reference/api.md
  - Architecture:
      - architecture.md
      - Layout of the repository: layout.md
