site_name: ripjax
site_description: A differentiable JAX simulator of the rotary inverted pendulum under pole-placement state feedback
repo_name: ripjax
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

theme:
  name: material
  font: false          # no Google fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

exclude_docs: |
  *.py
  *.sh
  __pycache__/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      use_pygments: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:          # --8<-- "results/paper/paper_vs_ripjax.md": tables as the code wrote them
      base_path: ["."]
      check_paths: true         # a missing file fails the build
  - pymdownx.arithmatex:        # $...$ and $$...$$, rendered by the KaTeX served with the site (offline)
      generic: true

extra_javascript:
  - assets/katex/katex.min.js
  - assets/katex/contrib/auto-render.min.js
  - javascripts/katex.js

extra_css:
  - assets/katex/katex.min.css
  - stylesheets/extra.css

plugins:
  - search
  - autorefs:
      resolve_closest: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:       # reST roles (:func:`x`) -> cross-references a strict build checks
              - docs/griffe_rst.py:RstToMarkdown
            docstring_style: google
            docstring_options:
              warn_missing_types: false      # types are given in the prose (shapes, units), not as annotations
            show_if_no_docstring: true       # every public name gets an anchor, so a cross-reference to it resolves
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: false
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            show_submodules: false
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            docstring_section_style: list

nav:
  - Home: index.md
  - Reproduction: reproduction.md
  - Pole search: search.md
  - A real rig: rig.md
  - The full model and presets: furuta.md
  - Identifying your rig: identify.md
  - Exporting a controller: export.md
  - CLI: cli.md
  - python-control interop: interop.md
  - Designer: design.md
  - Benchmarks: benchmarks.md
  - Multi-host / cluster: cluster.md
  - Architecture: architecture.md
  - Tests: testing.md
  - API reference:
      - Overview: api/index.md
      - Core: api/core.md
      - Closed loop: api/closed_loop.md
      - Metrics: api/metrics.md
      - Sharding: api/sharding.md
      - ripjax.paper: api/paper.md
      - ripjax.search: api/search.md
      - ripjax.identify: api/identify.md
      - ripjax.export: api/export.md
      - ripjax.viz: api/viz.md
      - ripjax.cli: api/cli.md
      - ripjax.design: api/design.md
