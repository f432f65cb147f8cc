site_name: jaxdrill
site_description: Drill-string vibrations (an axial-torsional-lateral nonsmooth model) simulated, swept and optimised with JAX and diffrax
docs_dir: docs
strict: true
# The scripts and data of docs/ are not pages: docs/fill_numbers.py fills the pages' measured
# numbers from docs/data/*.json, docs/cli_page.py writes api/cli.md from the parsers.
exclude_docs: |
  fill_numbers.py
  cli_page.py
  data/
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.suggest
    - toc.follow
  palette:
    primary: blue grey
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guide:
      - The model: model.md
      - One run: guide/one-run.md
      - Sweeps and maps: guide/sweeps.md
      - Multistability: guide/multistability.md
      - Mitigation schedules: mitigation.md
      - Top-drive control: control.md
      - Uncertainty: uncertainty.md
      - The distributed pipe: guide/pipe.md
      - Clusters: cluster.md
      - Performance: performance.md
  - Results against the paper: results.md
  - API reference:
      - Overview: api/index.md
      - Model: api/model.md
      - Solve: api/solve.md
      - Analysis: api/analysis.md
      - Sweeps: api/sweeps.md
      - Optimise: api/optimise.md
      - Plots: api/plots.md
      - Command line: api/cli.md
  - Changelog: changelog.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings are markdown (prose with **Arguments** lists), not a docstring
            # dialect: rendered as written.
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_root_members_full_path: false
            heading_level: 3
            members_order: source
            show_signature_annotations: false
            separate_signature: false
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
      # GitHub's anchors (Unicode kept, lower case), so a link such as
      # results.md#calibrating-ε-and-τ works on the site and on GitHub alike.
      slugify: !!python/object/apply:pymdownx.slugs.slugify
        kwds:
          case: lower
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
