site_name: taskstack
site_description: Torque control of robot arms with a stack of prioritised tasks and continuous task transitions (IDVA).
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      base_path: [!relative $config_dir]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [".", "backends", "robots"]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - "Concepts: levels, activations and IDVA": concepts.md
  - Tutorials:
      - Inserting, removing and moving tasks: tutorial-transitions.md
      - Joint limits, singularities and collisions: tutorial-constraints.md
      - Swapping simulators: tutorial-simulators.md
      - Reading a run: tutorial-reading-a-run.md
      - Writing a custom task: tutorial-custom-task.md
      - Bringing your own robot: tutorial-robot.md
  - Guides:
      - Writing a plugin: plugins.md
      - Joint limits, singularities, torque limits: safety.md
      - Collisions: collision.md
      - The command line: cli.md
      - Sweeps: sweeps.md
  - The math (spec): idva-spec.md
  - The paper's experiments: paper.md
  - Performance: performance.md
  - API reference: api.md
not_in_nav: |
  figures/**
exclude_docs: |
  generate_paper.py
  generate_concepts.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
