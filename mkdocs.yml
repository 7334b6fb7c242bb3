site_name: qdmod
site_description: >-
  A pluggable quality-diversity research library with the modular-robot benchmark of
  "MAP-Elites enables Powerful Stepping Stones and Diversity for Modular Robotics".
docs_dir: docs
site_dir: build/site   # build/ is git-ignored
strict: true

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
    - search.highlight
  palette:
    scheme: default
    primary: indigo

extra_css:
  - stylesheets/extra.css

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:          # --8<-- "examples/X.py" includes the examples as they run
      base_path: ["."]            # relative to the working directory: build from the repo root
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            extensions:               # Sphinx roles and grouped parameters to Markdown
              - docs/griffe_rst.py:RstToMarkdown

nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Concepts: concepts.md
  - Guides:
      - Choosing a strategy: strategies.md
      - The modular-robot benchmark: robot-benchmark.md
      - Viewing runs in Rerun: viewing-runs.md
      - Analysing stepping stones: stepping-stones.md
      - "Scaling out: Dask and SLURM": scaling.md
      - Reproducing the paper: reproducing-the-paper.md
      - Extending qdmod: extending.md
  - Examples: examples.md
  - API reference:
      - Optimizer, results, callbacks: api/optimizer.md
      - Tasks, representations, individuals: api/core.md
      - Strategies: api/strategies.md
      - Reference tasks: api/tasks.md
      - Robots: api/robots.md
      - Lineage: api/lineage.md
      - Analysis: api/analysis.md
      - Rerun viewer: api/viewer.md
      - Evaluation: api/evaluation.md
      - The paper's experiments: api/paper.md
      - Errors and packaging: api/errors.md
  - Changelog: changelog.md
