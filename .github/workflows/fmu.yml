# The pipeline a user forks: the project's CI (.ci/run: set-up as the README
# says, both FMUs built, the wheel smoke test, ruff, the tests), then the FMUs
# with their manifests checked by the regression kit, and published as
# artifacts; on a version tag (v1.2.3) they are attached to a GitHub release.
#
# It cannot run on the project's own machines, so .ci/run checks it
# statically: actionlint (syntax, expressions, shell) and zizmor (pinned
# actions, no template injection, least permissions).
name: FMU

on:
  push:
    branches: [main]
    tags: ["v*"]
  pull_request:

permissions: {}

concurrency:
  group: fmu-${{ github.ref }}
  cancel-in-progress: true

jobs:
  build:
    name: test, build and check the FMUs
    runs-on: ubuntu-24.04
    timeout-minutes: 60
    permissions:
      contents: read
    steps:
      - uses: actions/checkout@3d3c42e5aac5ba805825da76410c181273ba90b1  # v7.0.1
        with:
          # the commit time is the FMUs' build date (SOURCE_DATE_EPOCH)
          fetch-depth: 1
          persist-credentials: false
      - uses: actions/setup-python@5fda3b95a4ea91299a34e894583c3862153e4b97  # v7.0.0
        with:
          python-version: "3.11"
      - name: the mingw-w64 cross compiler (win64 binaries)
        run: sudo apt-get install -y -q gcc-mingw-w64-x86-64
      - name: CI (set-up, both FMUs, wheel smoke test, ruff, tests)
        run: bash .ci/run
      - name: the FMUs, rebuilt reproducibly, with their manifests
        run: |
          . .venv/bin/activate
          SOURCE_DATE_EPOCH="$(git log -1 --format=%ct)"
          export SOURCE_DATE_EPOCH
          python build_fmu.py --dest artifact
          python build_fmu.py --native --dest artifact
          python build_fmu.py --native --fmi-version 3 --dest artifact
          sha256sum artifact/*.fmu
      - name: the regression kit against the three FMUs
        run: |
          . .venv/bin/activate
          for fmu in EnginePylonWing EnginePylonWingNative EnginePylonWingNative-fmi3; do
            python -m harness regress "artifact/$fmu.fmu" --suite harness/data/regression \
              --out "artifact/regression/$fmu"
          done
      - uses: actions/upload-artifact@bbbca2ddaa5d8feaa63e36b76fdaad77386f024f  # v7.0.0
        if: ${{ !cancelled() }}
        with:
          name: fmus
          path: |
            artifact/*.fmu
            artifact/*.fmu.json
            artifact/regression/
          if-no-files-found: error

  release:
    name: attach the FMUs to the release
    needs: build
    if: ${{ startsWith(github.ref, 'refs/tags/v') }}
    runs-on: ubuntu-24.04
    timeout-minutes: 10
    permissions:
      contents: write     # creating the release
    steps:
      - uses: actions/download-artifact@3e5f45b2cfb9172054b4087a40e8e0b5a5461e7c  # v8.0.1
        with:
          name: fmus
          path: artifact
      - name: the release, with the FMUs, manifests and regression reports
        env:
          GH_TOKEN: ${{ github.token }}
          TAG: ${{ github.ref_name }}
          REPO: ${{ github.repository }}
        run: |
          tar -czf regression-reports.tar.gz -C artifact regression
          gh release create "$TAG" --repo "$REPO" --verify-tag --title "$TAG" \
            --notes "FMUs of $TAG with their manifests (sha256 of every member) and the regression reports; see CHANGELOG.md" \
            artifact/*.fmu artifact/*.fmu.json regression-reports.tar.gz
