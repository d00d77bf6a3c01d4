# The documentation site: `make docs` (mkdocs build --strict) writes it into build/site.
site_name: pwlreduce
site_description: Model order reduction of slow–fast continuous piecewise-linear systems
docs_dir: docs
site_dir: build/site
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Examples:
      - Bilinear damping: example-bilinear-damping.md
      - Bilinear stiffness: example-bilinear-stiffness.md
  - Reproducing the paper: reproduce.md
  - Several elements (max–min ROMs): lattice.md
  - Reading the command line's output: command-line.md
  - Parameter sensitivities: sensitivity.md
  - Damper design: damper-design.md
  - Stability charts: charts.md
  - Design: design.md
  - Performance: performance.md
  - API reference: api.md

# the tutorial and example pages are executed during the build (their output and figures shown)
hooks:
  - tools/mkdocs_hooks.py

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_submodules: false
            merge_init_into_class: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
