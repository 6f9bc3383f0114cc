site_name: formation-env
site_description: Potential-field formation control of unicycle robots as a PettingZoo / Gymnasium benchmark
repo_name: formation-env
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  gen/
not_in_nav: |
  reproduction/scores.md
  entries/*_*.md
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    scheme: default
nav:
  - Getting started: index.md
  - The environment: environment.md
  - Variants:
      - Gallery: variants/index.md
      - Aggregation: variants/Aggregation.md
      - AggregationAnchored: variants/AggregationAnchored.md
      - OrientedAggregation: variants/OrientedAggregation.md
      - Tracking: variants/Tracking.md
      - OrientedTracking: variants/OrientedTracking.md
      - ObstacleTracking: variants/ObstacleTracking.md
      - OrientedObstacleTracking: variants/OrientedObstacleTracking.md
      - RandomObstacles: variants/RandomObstacles.md
      - NarrowGap: variants/NarrowGap.md
      - BlockedPath: variants/BlockedPath.md
      - Swarm: variants/Swarm.md
      - NoisyTracking: variants/NoisyTracking.md
      - FollowerFailure: variants/FollowerFailure.md
      - LargeSwarm: variants/LargeSwarm.md
      - HugeSwarm: variants/HugeSwarm.md
      - LossyComms: variants/LossyComms.md
      - UnlabelledAggregation: variants/UnlabelledAggregation.md
      - UnlabelledSwarm: variants/UnlabelledSwarm.md
      - UnlabelledLargeSwarm: variants/UnlabelledLargeSwarm.md
      - UnlabelledHugeSwarm: variants/UnlabelledHugeSwarm.md
  - The paper, reproduced: reproduction.md
  - The baseline controller: baseline.md
  - Benchmarking: benchmarking.md
  - Training: training.md
  - Model zoo:
      - Leaderboard: zoo.md
      - Entries: entries/index.md
  - MARL libraries and Ray: marl.md
  - Swarms: swarms.md
  - Safety and unlabelled formations: safety.md
  - Performance: performance.md
  - Hardening: hardening.md
  - Architecture: architecture.md
  - API reference: api.md
  - Changelog: changelog.md
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - md_in_html
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.arithmatex
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
