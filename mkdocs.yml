site_name: dragaware
site_description: Drag-aware quadrotor trajectory planning, with the full OCP as ground truth
docs_dir: docs
site_dir: out/site
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - navigation.sections
nav:
  - Home: index.md
  - Guide:
      - Getting started (the README): guide/index.md
      - Install, run, test: guide/install.md
      - The code: guide/architecture.md
      - Data: guide/data.md
      - The learned penalty: guide/learned_penalty.md
      - Planning: guide/planning.md
      - Plans that hold on another vehicle: guide/robustness.md
      - Controller or planner: guide/controller_or_planner.md
      - The OCPs: guide/ocp.md
      - Reproducing the paper: guide/reproduction.md
      - The simulator and its checks: guide/simulator.md
  - Tutorials:
      - 1. Quickstart: tutorials/01_quickstart.py
      - 2. The vehicle and the closed loop: tutorials/02_vehicle_and_closed_loop.py
      - 3. Min-snap as a QP: tutorials/03_minsnap_qp.py
      - 4. Data and the learned penalty: tutorials/04_learned_penalty.py
      - 5. Drag-aware planning: tutorials/05_drag_aware_planning.py
      - 6. Relaxations: tutorials/06_relaxations.py
      - 7. Change your controller or your planner?: tutorials/07_controller_or_planner.py
  - Results:
      - The paper reproduced: results/paper/index.md
      - Learned penalties, exact planner, relaxation limit: results/experiments/index.md
  - Interfaces: interfaces.md
  - Running on a Dask cluster: cluster.md
  - API reference: api.md
extra_css:
  - stylesheets/extra.css
hooks:
  - docs/hooks/mathml.py  # LaTeX in $...$ and $$...$$ typeset as MathML when the site is built
  - docs/hooks/sphinx_roles.py  # the docstrings' :func: and :mod: roles as code, linked to their entries
plugins:
  - search
  - mkdocs-jupyter:
      include: ["tutorials/*.py"]
      execute: true
      allow_errors: false
      include_source: true
      cache: false  # run every tutorial on each build: a cached page keeps what an older build drew
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            docstring_style: google
            heading_level: 2
            show_root_heading: true
            show_root_full_path: true
