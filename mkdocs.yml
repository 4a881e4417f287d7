# The documentation site: `uv run mkdocs serve` shows it, `uv run mkdocs build --strict` (CI)
# fails on a broken link or anchor. The CLI and REST references are generated at build time
# by docs/gen/reference.py from the real parsers and the API's OpenAPI document.
site_name: Trotter
site_description: A browser-based trot gait designer for 12-servo quadruped robots.
docs_dir: docs
exclude_docs: |
  gen/
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen/reference.py
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
# A page left out of the nav is only noted (other pages may link it); a broken link or
# anchor is a warning, which --strict turns into a failure.
validation:
  nav:
    omitted_files: info
    not_found: warn
    absolute_links: info
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: warn
nav:
  - Home: index.md
  - Getting started: getting_started.md
  - User guide:
      - The designer: designer.md
      - Your robot: your_robot.md
      - Physics and balance: physics_and_balance.md
      - Feet and falls: feet_and_falls.md
      - Tuning: tuning.md
      - Driving: driving.md
      - Servos and calibration: servos_and_calibration.md
      - PCA9685 on a Raspberry Pi: pca9685.md
      - Arduino firmware: firmware.md
      - The network and tokens: network.md
      - Signals and exit codes: signals.md
  - Reference:
      - Command line: cli.md
      - REST API: rest_api.md
      - File formats: file_formats.md
      - Conventions: conventions.md
      - Python API: python_api.md
      - Errors: errors.md
  - Developer guide:
      - Layers: layers.md
      - Tests: testing.md
      - Benchmarks: benchmarks.md
      - Mutation testing: mutation_testing.md
      - CI: ci.md
