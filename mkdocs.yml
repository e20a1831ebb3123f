site_name: vision-guidance
site_description: Gymnasium environments of monocular-vision UAV guidance (Watanabe, Johnson and Calise, AIAA 2007-6865), the paper's guidance laws, stronger laws and RL agents on the same tasks.
repo_name: vision-guidance
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  _scripts/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Use: usage.md
  - Missions:
      - Rendezvous: missions/rendezvous.md
      - Obstacle avoidance: missions/obstacle-avoidance.md
      - Moving target: missions/moving-target.md
  - Laws and the optimality gap: laws.md
  - Filters: filters.md
  - Training: training.md
  - Results: results.md
  - Scale-out: scale-out.md
  - Speed: speed.md
  - Hardening: hardening.md
  - Decisions the paper leaves open: decisions.md
  - Design: design.md
  - API reference:
      - Environments: reference/envs.md
      - Policies: reference/policies.md
      - Training and evaluation: reference/train.md
  - Layout: layout.md
