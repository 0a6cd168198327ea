# The project's documentation: `.venv/bin/mkdocs build --strict` (or `mkdocs serve` to read it
# locally); installed with `pip install -e '.[docs]'`. Every page is Markdown under docs/.
site_name: lqrl-study
site_description: >-
  LQR+L (Losey & O'Malley, ACM THRI 2019): the method, the paper's simulations, the OpenWrist
  user study and its analysis
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true

validation:
  nav:
    omitted_files: info  # a page not in the nav is still built (link it from a page)
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Guides:
      - Running a session: guide/experimenter.md
      - Analysing a study: guide/analyst.md
      - Planning a study: guide/planning.md
      - The lab (LSL): guide/lab.md
      - Sharing the data (BIDS, Parquet): sharing.md
      - Working on lqrl-study (tests): guide/contributing.md
  - Reference:
      - The method, equation by equation: method.md
      - The protocol file: reference/protocol.md
      - The stored data: reference/data.md
      - The design: design.md
  - Results:
      - Section 6 simulations: results/section6.md
      - The simulated Section 7: results/section7.md
      - Benchmarks: results/benchmarks.md
  - API:
      - lqrl: api/lqrl.md
      - person: api/person.md
      - hardware: api/hardware.md
      - study: api/study.md
      - analysis: api/analysis.md
  - Notes:
      - The person model's log: notes/person-model-log.md
