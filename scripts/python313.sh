# Sourced by the scripts that need Python 3.13 (the Python of Blender 5.1+ and of its bpy
# wheels). Debian 12 packages none, Debian 13 has python3.13; pyenv's shim of a version that is
# not active is a command that fails, so each candidate is run, not only looked up.
#   find_python313   prints the first working one of $PYTHON313, python3.13 on PATH and pyenv's
#                    3.13.x, or nothing (status 1)
find_python313() {
  local c
  for c in "${PYTHON313:-}" python3.13 "$HOME"/.pyenv/versions/3.13*/bin/python3; do
    [ -n "$c" ] || continue
    if "$c" -c 'import sys; assert sys.version_info[:2] == (3, 13)' >/dev/null 2>&1; then
      command -v "$c"
      return 0
    fi
  done
  return 1
}
