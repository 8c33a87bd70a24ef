site_name: roadbench
site_description: The open benchmark for drive-by road-profile and vehicle-parameter estimation
repo_url: https://github.com/roadbench/roadbench
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [., plugins]
          options:
            docstring_style: sphinx
            show_source: false
            members_order: source
            show_signature_annotations: true
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
exclude_docs: |
  *.py
  figures/*.csv
not_in_nav: |
  design.md
nav:
  - Home: index.md
  - Tutorials:
      - A first run: first-run.md
      - Writing an estimator: writing-an-estimator.md
      - What an estimator needs: capabilities.md
      - Submitting an estimator: submitting.md
      - Installing roadbench: install.md
      - Learning with Gymnasium: environments.md
      - Assessing a measured drive: assess.md
  - Guide:
      - The model: model.md
      - The worlds: world.md
      - Measured road profiles: profiles.md
      - Results: results.md
      - The ceiling: ceiling.md
      - The paper, reproduced: paper.md
      - Validation: validation.md
      - Performance: performance.md
      - Reliability: reliability.md
      - Security model: security.md
      - Tyre contact: contact.md
      - Pavement modes: convergence.md
      - Notes on the paper: paper-notes.md
  - Development:
      - Development: development.md
      - Architecture: architecture.md
  - API reference:
      - reference/index.md
      - roadbench: reference/roadbench.md
      - roadbench.physics: reference/roadbench-physics.md
      - roadbench.scenarios: reference/roadbench-scenarios.md
      - roadbench.condition: reference/roadbench-condition.md
      - roadbench.estimation: reference/roadbench-estimation.md
      - roadbench.bench: reference/roadbench-bench.md
      - roadbench.env: reference/roadbench-env.md
      - roadbench.testing: reference/roadbench-testing.md
      - roadbench.assess: reference/roadbench-assess.md
      - roadbench.paper: reference/roadbench-paper.md
