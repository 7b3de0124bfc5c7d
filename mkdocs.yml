# The documentation site: .venv/bin/pip install -e '.[docs]' && .venv/bin/mkdocs build --strict
# (or `mkdocs serve`). .ci/run builds it after the tests.
site_name: terl
site_description: Reference implementation of TERL (Transfer Expert Reinforcement Learning)
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _ext/
  icub_scene_search.json
  generated/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The agent as a library: library.md
  - Experiments and reproduction: experiments.md
  - The iCub arm: icub.md
  - Meta-World and SAC: metaworld.md
  - Sweeps and clusters: sweeps.md
  - Faults: faults.md
  - Configuration and command line: reference.md
  - Results:
      - Reproduction: results.md
      - Ablation: ablation.md
      - Meta-World: metaworld_results.md
  - Spec: spec.md
  - Decisions: decisions.md
  - Architecture: architecture.md
  - API reference:
      - terl: api/index.md
      - Public agent: api/agent.md
      - Configuration: api/config.md
      - Environments: api/envs.md
      - Agent equations: api/kernel.md
      - Engine: api/engine.md
      - Experiments: api/experiments.md
      - Studies: api/studies.md
      - Analysis: api/analysis.md
      - Command line: api/cli.md
  - Changelog: changelog.md

hooks:
  - docs/_ext/reference_tables.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            extensions:
              - docs/_ext/sphinx_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_if_no_docstring: true
            members_order: source
            filters: ["!^_[^_]"]
            show_submodules: false
            heading_level: 2
            separate_signature: true
            show_signature_annotations: true
