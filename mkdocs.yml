site_name: Skillworks
site_description: Hierarchical reinforcement learning with skills and options in 2-D worlds
docs_dir: docs
site_dir: site
exclude_docs: |
  *.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Architecture: architecture.md
  - How-to guides:
      - Your own skill: howto/skill.md
      - Your own world or layout: howto/world.md
      - Your own learner: howto/learner.md
      - An ablation sweep: howto/ablation.md
      - Save and load: howto/save-load.md
  - Learners:
      - Course reproductions: learners/course.md
  - Benchmarks: benchmarks.md
  - Reference:
      - options: api/options.md
      - skills: api/skills.md
      - worlds: api/worlds.md
      - skillworks: api/skillworks.md
      - Checkpoint format: checkpoints.md
      - Limits and guarantees: limits.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/sphinx_roles.py:SphinxRoles
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_submodules: false
            show_if_no_docstring: false
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
