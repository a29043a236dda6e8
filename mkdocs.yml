# The documentation site: `./run docs` builds it into site/ with --strict (every warning is an
# error); CI builds it too (.ci/run). Why MkDocs: docs/contributing.md, "The documentation site".
site_name: pvfc
site_description: Velocity field control of robot arms from joint position measurements only
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false   # the built pages open from the file system too (file://.../x.html)
exclude_docs: |
  CONTRACTS.md
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
  palette:
    primary: teal

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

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
              warn_missing_types: false   # the signature's annotations say it; not every helper has one
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Use it:
      - Scenarios: scenarios.md
      - Your own arm: own-arm.md
      - Fields: fields.md
      - Velocity estimators: estimators.md
      - Controllers and baselines: controllers.md
      - Simulation, model error, real time, safety: simulation.md
      - Friction, armature and identified dynamics: dynamics.md
      - On a real Franka: hardware.md
      - Tuning (Appendix A): tuning.md
      - Sweeps: sweeps.md
      - Python API: python-api.md
      - Outputs: outputs.md
      - The verdict and metrics: verdict.md
  - Results:
      - Every arm: arms.md
      - Performance and benchmarks: performance.md
  - Project:
      - Security and limits: security.md
      - Tests, portability and hostile input: testing.md
      - Layout and contributing: contributing.md
  - API reference: api.md
