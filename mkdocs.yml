site_name: bimanual
site_description: >-
  Two-layer attention optimization for bimanual coordination (Ting & Li): a pong model, LQ
  tracking, attention allocation, rallies - library, command line and reproduction report.
repo_name: bimanual
docs_dir: docs
site_dir: site
strict: true
# the site's own build code (the docstring converter, the MathML hook, the site check)
exclude_docs: |
  _ext/
hooks:
  - docs/_ext/hooks.py

theme:
  name: material
  # system fonts: the site needs no network to be read (no web-font download)
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      accent: indigo

nav:
  - Home: index.md
  - Examples gallery: gallery.md
  - Tutorials:
      - One collision: tutorials/one-collision.md
      - A rally: tutorials/rally.md
      - A sweep: tutorials/sweep.md
      - The environment: tutorials/environment.md
  - Reading the paper:
      - Reading notes: reading-notes.md
      - Paper mapping: paper-mapping.md
      - Calibration: calibration.md
  - Beyond the paper:
      - Quality of the estimate (20): estimate-quality.md
      - Stability of the rally: stability.md
      - Coupled actuators: coupling.md
      - Juggling (several balls): juggling.md
  - Formats and interfaces:
      - Scenarios and tasks: scenarios.md
      - Sweeps: sweeps.md
      - Batch input and output: batch-io.md
      - Limits and bad input: limits.md
      - The environment (Gymnasium): environment.md
      - Tables (pandas, Jupyter): tables.md
  - API reference:
      - bimanual: reference/index.md
      - Upper layer (attention): reference/attention.md
      - Model and lower layer: reference/model.md
      - Rallies and scenarios: reference/rally.md
      - Sweeps: reference/sweeps.md
      - Claims and reproduce: reference/reproduce.md
      - Figures: reference/plotting.md
      - Environment: reference/envs.md
      - Command line: reference/cli.md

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
  - pymdownx.arithmatex:
      generic: true

extra_css:
  - stylesheets/extra.css

plugins:
  - search
  - markdown-exec
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            # the docstrings' Sphinx roles and .. math:: as links and formulas
            extensions:
              - docs/_ext/sphinx_markup.py:SphinxMarkup
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2

validation:
  nav:
    omitted_files: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
