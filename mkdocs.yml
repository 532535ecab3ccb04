site_name: auv-mujoco
site_description: A MuJoCo testbed for containment control of networked AUVs (Peng et al. 2015, PNDSC)
docs_dir: docs
site_dir: site
use_directory_urls: false
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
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
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            extensions:
              - tools/griffe_docstrings.py:PlainDocstrings
            filters: ["!^_"]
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
  - Using it:
      - Commands: cli.md
      - Scenarios: scenarios.md
      - Scenario reference: scenario-reference.md
      - The run directory: run-directory.md
      - Recordings and the viewer: viewer.md
      - MCAP export for ROS tools: mcap.md
      - Sweeps: sweeps.md
  - The model and the law:
      - Equations: equations.md
      - The plant: plant.md
      - Laws: laws.md
      - Writing your own law: controllers.md
      - Baselines: baselines.md
  - Results:
      - The paper's example: results.md
      - Claims robustness: claims-robustness.md
  - Beyond the paper:
      - The network: network.md
      - Ocean currents: currents.md
      - Thrusters: thrusters.md
      - Vehicles with bodies: bodies.md
      - Learning: learning.md
  - Development:
      - Design: design.md
      - Native core: native.md
      - Performance: performance.md
      - Testing: testing.md
      - Mutation testing: mutation-testing.md
  - API reference:
      - Overview: api.md
      - Scenario and loop: api/scenario-loop.md
      - Controllers: api/controllers.md
      - Plant and world: api/plant-world.md
      - Analysis, sinks and environments: api/outputs.md
