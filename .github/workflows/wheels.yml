# The native wheel (packaging/native_wheel) for the platforms the project's Linux CI machine
# cannot build or run: Windows x64, macOS arm64 and x86-64, and manylinux_2_28 x86-64 (glibc
# 2.28, the floor of Blender 4.2). cibuildwheel's options live in pyproject.toml
# [tool.cibuildwheel]; each wheel is installed in a clean venv and run through the add-on's
# loader by packaging/check_wheel.py (closed-form expansion, a certified map). The wheels are
# kept as artifacts. Which platform is built and tested where: docs/platforms.md.
name: wheels

on:
  workflow_dispatch:
  push:
    tags: ["v*"]
  pull_request:
    paths: ["native/**", "CMakeLists.txt", "packaging/**", "pyproject.toml",
            "addon/spharm_tools/_load_native.py", ".github/workflows/wheels.yml"]

jobs:
  wheels:
    name: ${{ matrix.platform }}
    runs-on: ${{ matrix.os }}
    strategy:
      fail-fast: false
      matrix:
        include:
          - {os: ubuntu-latest, platform: manylinux_2_28_x86_64, arch: x86_64}
          - {os: windows-latest, platform: win_amd64, arch: AMD64}
          - {os: macos-14, platform: macosx_arm64, arch: arm64}
          - {os: macos-13, platform: macosx_x86_64, arch: x86_64}
    steps:
      - uses: actions/checkout@v4
      - uses: pypa/cibuildwheel@v2.22.0
        with:
          package-dir: packaging/native_wheel
          output-dir: wheelhouse
          config-file: pyproject.toml
        env:
          CIBW_ARCHS: ${{ matrix.arch }}
      - uses: actions/upload-artifact@v4
        with:
          name: spharm-native-${{ matrix.platform }}
          path: wheelhouse/*.whl
