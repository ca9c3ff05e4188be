# Release: the wheels `pip install dmt22` serves, built and tested on every platform, and the sdist;
# published to PyPI by trusted publishing when a tag v* is pushed. Pull requests build and test the
# same matrix without publishing. Checked with actionlint in .ci/run (it cannot run there).
name: release

on:
  push:
    tags: ["v*"]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

jobs:
  wheel:
    name: wheel ${{ matrix.platform.name }}
    runs-on: ${{ matrix.platform.runner }}
    strategy:
      fail-fast: false
      matrix:
        platform:
          - { name: linux-x86_64, runner: ubuntu-24.04, target: x86_64, manylinux: "2_28" }
          - { name: linux-aarch64, runner: ubuntu-24.04-arm, target: aarch64, manylinux: "2_28" }
          - { name: macos-x86_64, runner: macos-13, target: x86_64, manylinux: "auto" }
          - { name: macos-arm64, runner: macos-14, target: aarch64, manylinux: "auto" }
          - { name: windows-x86_64, runner: windows-2022, target: x64, manylinux: "auto" }
    steps:
      - uses: actions/checkout@v5
      - uses: actions/setup-python@v6
        with:
          python-version: "3.12"
      - name: Build the abi3 wheel
        uses: PyO3/maturin-action@v1
        with:
          target: ${{ matrix.platform.target }}
          manylinux: ${{ matrix.platform.manylinux }}
          args: --release --locked --out dist
      - uses: actions/upload-artifact@v6
        with:
          name: wheel-${{ matrix.platform.name }}
          path: dist
      - uses: dtolnay/rust-toolchain@stable
      - name: Rust core tests
        run: cargo test -p dmt22-core --locked --release
      - name: Python tests on the built wheel
        shell: bash
        run: |
          python -m pip install --upgrade pip
          python -m pip install dist/*.whl
          python -m pip install --find-links dist "dmt22[dev]"
          python -m pytest -q

  sdist:
    name: sdist
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v5
      - name: Build the sdist
        uses: PyO3/maturin-action@v1
        with:
          command: sdist
          args: --out dist
      - name: The sdist builds and installs from scratch
        run: |
          python -m pip install dist/*.tar.gz
          dmt22 --version
      - uses: actions/upload-artifact@v6
        with:
          name: sdist
          path: dist

  publish:
    name: publish to PyPI
    if: startsWith(github.ref, 'refs/tags/v')
    needs: [wheel, sdist]
    runs-on: ubuntu-24.04
    environment:
      name: pypi
      url: https://pypi.org/project/dmt22/
    permissions:
      id-token: write # trusted publishing: no token is stored in the repository
    steps:
      - uses: actions/download-artifact@v7
        with:
          path: dist
          merge-multiple: true
      - name: The tag is the package version
        run: |
          version="${GITHUB_REF_NAME#v}"
          ls dist/dmt22-"$version"-*.whl dist/dmt22-"$version".tar.gz
      - uses: pypa/gh-action-pypi-publish@release/v1
