#!/usr/bin/env bash
# Copies the add-on's package into DEST/spharm_tools: its Python modules, its manifest and its
# package data (population/report_page.html, the report's page template). These are the files
# of the extension zip besides the wheels (scripts/package_extension.sh stages them so).
#   scripts/stage_addon.sh DEST
set -euo pipefail
mkdir -p "$1"
dest=$(cd "$1" && pwd)
cd "$(dirname "$0")/../addon"
find spharm_tools \( -name '*.py' -o -name '*.toml' -o -name '*.html' \) -not -path '*/_wheels/*' |
  while read -r f; do mkdir -p "$dest/$(dirname "$f")"; cp "$f" "$dest/$f"; done
