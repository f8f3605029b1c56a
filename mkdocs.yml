site_name: cr_jax
site_description: A differentiable JAX simulator of cable-driven continuum robots
docs_dir: docs
# The hook's source lives in docs/ but is not a page of the site.
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

nav:
  - Getting started: index.md
  - User guide:
      - Robots: guide/robots.md
      - Statics: guide/statics.md
      - Motor inputs: guide/motor-inputs.md
      - Dynamics: guide/dynamics.md
      - Sweeps: guide/sweeps.md
      - Derivatives and inverse statics: guide/derivatives.md
      - Path following: guide/control.md
      - Identification: guide/identification.md
      - A real robot (OpenCR FTDCR v4): guide/real_robot.md
      - MuJoCo export: guide/mujoco.md
      - Command line: guide/cli.md
      - The paper's results: guide/paper.md
      - Performance: guide/performance.md
      - Development: guide/development.md
  - Model: model.md
  - API: api.md
  # docs/hooks/notebooks.py appends "Notebooks": one page per notebooks/*.ipynb, generated at
  # build time from the executed notebook.

hooks:
  - docs/hooks/notebooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # Read the source statically (griffe): building the docs needs neither jax nor
            # an importable package.
            allow_inspection: false
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            heading_level: 3

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

validation:
  links:
    # docs/model.md links each deviation to its test (../tests/...): files of the repository
    # outside the docs tree, on purpose. Anchors inside the docs are still validated.
    not_found: info
    anchors: warn
