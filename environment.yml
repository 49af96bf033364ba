# conda path: conda env create -f environment.yml && conda activate rlkit && jupyter lab notebooks/
# Python comes from conda-forge; every Python package is pinned by requirements.lock, the same file that
# `python3 bootstrap.py` installs, so the conda and pip installs agree by construction.
name: rlkit
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r requirements.lock
      - -e .
