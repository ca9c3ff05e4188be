# The documentation site: mkdocs-material pages in docs/, the API reference built from the
# docstrings by mkdocstrings. `mkdocs build --strict` runs in .ci/run; `mkdocs serve` previews it.
site_name: dmt22
site_description: Recognise assembly primitives from event-camera data, with a Rust core
repo_url: https://github.com/dmt22/dmt22
docs_dir: docs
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
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - pymdownx.arithmatex:
      generic: true
# docs/index.md includes README.md through this hook, which rewrites the README's links (written
# for GitHub, relative to the repository root) so that they resolve on the site too.
hooks:
  - docs/hooks/readme_links.py
exclude_docs: |
  /hooks/
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [python]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            separate_signature: true
            show_signature_annotations: true
nav:
  - Guide:
      - Home: index.md
      - Quick start: quickstart.md
      - Reading and writing files: formats.md
      - The filters: filters.md
      - The synthetic corpus: corpus.md
      - Features: features.md
      - Training and protocols: training.md
      - The grid on Ray: grid.md
      - Inference and live: inference.md
      - Publishing to a robot cell: publishing.md
      - Viewer, torch and tonic: viewer.md
  - Results:
      - The paper's table: results.md
      - The paper grid's report: results/paper-grid/report.md
      - Classifier results: classifiers.md
      - Other benches: generalisation.md
      - Denoising benchmark: denoising.md
      - Performance: performance.md
      - Mutation testing: mutation.md
  - Design:
      - Design: design.md
      - Architecture: architecture.md
      - Bad input and fuzzing: robustness.md
  - Reference:
      - API reference: reference/index.md
      - dmt22: reference/dmt22.md
      - dmt22.io: reference/io.md
      - dmt22.filters: reference/filters.md
      - dmt22.features: reference/features.md
      - dmt22.synth: reference/synth.md
      - dmt22.denoise: reference/denoise.md
      - dmt22.run: reference/run.md
      - dmt22.view: reference/view.md
      - dmt22.learn: reference/learn.md
      - dmt22.cli: reference/cli.md
      - Changelog: changelog.md
      - Cutting a release: releasing.md
