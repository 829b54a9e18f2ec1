# The documentation site: the README, the architecture, the reliability and reproduction
# reports, the notebooks executed at build time, and the API reference from the docstrings.
# Build: pip install -e ".[docs]" && mkdocs build --strict   (warnings are errors; executes the
# notebooks, a few minutes). tests/test_docs.py builds it the same way with
# STARTRACK_DOCS_EXECUTE=false: the same run of the suite executes the notebooks with nbmake.
site_name: startrack-jax
site_description: Star-tracker science after Fialho (2017) in JAX
docs_dir: docs
theme:
  name: material
  features: [navigation.sections, content.code.copy]
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
nav:
  - Overview: README.md
  - Architecture: ARCHITECTURE.md
  - Reliability: RELIABILITY.md
  - Reproduction report: REPRODUCTION.md
  - Notebooks:
      - Photometry: notebooks/photometry.ipynb
      - Lower bound: notebooks/lower_bound.ipynb
      - Catalogue and observations: notebooks/catalogue_and_observations.ipynb
      - Pyramid: notebooks/pyramid.ipynb
      - Image processing: notebooks/image_processing.ipynb
      - Real sky: notebooks/real_sky.ipynb
  - API reference:
      - photometry: api/photometry.md
      - bound: api/bound.md
      - startrack_jax: api/startrack_jax.md
      - startrack_jax.starid: api/starid.md
      - startrack_jax.sensor and solve: api/sensor_solve.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      cache: false  # nothing written outside the site folder
      execute: !ENV [STARTRACK_DOCS_EXECUTE, true]
      allow_errors: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_submodules: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
