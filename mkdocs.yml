# Documentation site: `pip install -e ".[docs]"` then `mkdocs build --strict` (offline; warnings fail).
site_name: jaxaero
site_description: Differentiable bridge-deck aerodynamics in JAX
repo_url: https://example.invalid/jaxaero   # placeholder: no network is used at build time
edit_uri: ""
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.py
  __pycache__/
  figures/make_figures.py
hooks:
  - docs/hooks.py        # renders the docstrings' Sphinx roles (:func:`x` → x as code)
theme:
  name: material
  font: false            # system fonts: nothing fetched when the pages are viewed offline
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false     # rendered with the committed outputs (scripts/run_notebooks.py writes them)
      include_source: true
      ignore_h1_titles: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              # the package documents grouped parameters ("eta0, eta_dot0: …") and types in prose
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: false
            separate_signature: true
            heading_level: 2
markdown_extensions:
  - admonition
  - attr_list          # explicit heading ids ({#iabse-1-1a}) that docstrings and tests cite
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - Design (layers, protocol, numerics): concepts/design.md
      - Sign conventions and reduced quantities: concepts/conventions.md
      - Flutter-derivative conventions: concepts/flutter-derivatives.md
      - Force models and which to use: concepts/force-models.md
  - How-to:
      - Case files, the model catalogue and round trips: howto/case-files.md
      - Bring your own FE modes: howto/fe-modes.md
      - Bring wind-tunnel flutter derivatives: howto/wind-tunnel-fds.md
      - From wind-tunnel records to a flutter check: howto/wind-tunnel-records.md
      - Fit hysteresis loops: howto/hysteresis-loops.md
      - Run an ensemble on GPU or several hosts: howto/ensembles.md
      - Design TMDs and sections with exact gradients: howto/design.md
      - Probabilistic flutter (random inputs, P_f, β): howto/reliability.md
      - Hopf points, limit cycles, triggering amplitude: howto/stability.md
  - Reference values and sources: reference-values.md
  - Notebooks:
      - Reproductions and how they are checked: notebooks.md
      - Flutter sensitivities (IABSE 1.1a): notebooks/flutter_sensitivity.ipynb
      - Buffeting ensembles: notebooks/buffeting_ensembles.ipynb
      - D10 hysteresis: notebooks/diana2010_hysteresis.ipynb
      - D13 band superposition: notebooks/diana2013_band_superposition.ipynb
      - K17 models: notebooks/kavrakov2017_models.ipynb
      - M25 Tacoma: notebooks/mataich2025_tacoma.ipynb
      - C22 skew winds: notebooks/costa2022_skew_winds.ipynb
      - Identification through the simulator: notebooks/identification_through_the_simulator.ipynb
      - Probabilistic flutter and design: notebooks/probabilistic_flutter_and_design.ipynb
      - Nonlinear stability: notebooks/nonlinear_stability.ipynb
  - API reference:
      - Conventions, structure, kinematics: api/core.md
      - Aerodynamic data: api/aero.md
      - Wind: api/wind.md
      - Force models: api/forces.md
      - Simulation, ensembles, XLA settings: api/simulate.md
      - Flutter: api/flutter.md
      - Nonlinear stability: api/stability.md
      - Frequency-domain buffeting: api/buffeting.md
      - Reliability and design: api/reliability.md
      - Identification: api/identification.md
      - Case files and CLI: api/io.md
