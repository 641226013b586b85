#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build of the native core, its GoogleTest units
# and the _native module (folder build-sanitize/, never the tree's own module), then the C++
# units and a subset of the Python tests against that module. Exits non-zero on any finding:
# UBSan is made fatal (-fno-sanitize-recover) and ASan aborts on the first error.
#   bash scripts/sanitize.sh                # units + the default Python subset
#   bash scripts/sanitize.sh tests/core/x.py # units + the given pytest arguments
# The last result is recorded in bench/results/sanitize.md.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=build-sanitize
py=${PYTHON:-python3}
flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g -O1"
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSPHARM_ARCH=x86-64-v2 \
  -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DSPHARM_MODULE_DIR="$PWD/$dir/python/spharm_tools" \
  -DPython_EXECUTABLE="$(command -v "$py")" >/dev/null
export ASAN_OPTIONS=abort_on_error=1:detect_leaks=0:strict_init_order=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# The C++ units first (core and tests only), so that their result comes before the slower
# sanitized build of the bindings.
if grep -q '^build spharm_gtest[ :]' "$dir/build.ninja"; then
  cmake --build "$dir" --target spharm_gtest
  ctest --test-dir "$dir" --output-on-failure
fi
cmake --build "$dir"
# The add-on's package (modules and package data) beside the sanitized module, so the tree's
# own build is untouched.
bash scripts/stage_addon.sh "$dir/python"
# Python is not built with ASan: the runtime must be loaded first. Leak checking is off (the
# interpreter's own allocations at exit are not ours).
asan=$(${CXX:-c++} -print-file-name=libasan.so)
ubsan=$(${CXX:-c++} -print-file-name=libubsan.so)
if [ $# -eq 0 ]; then
  set -- tests/core/test_contract.py tests/core/test_fuzz.py tests/core/test_mesh_check.py \
    tests/core/test_mesh_io.py tests/core/test_stps.py tests/core/test_basis.py \
    tests/core/test_reconstruction.py tests/core/test_registration.py
fi
LD_PRELOAD="$asan $ubsan" PYTHONPATH="$PWD/$dir/python" OMP_NUM_THREADS=2 \
  "$py" -m pytest -q -p no:cacheprovider "$@"
