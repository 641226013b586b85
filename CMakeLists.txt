# spharm-tools: the native core (spharm_core), its GoogleTest units, and the pybind11
# module `_native`, placed inside addon/spharm_tools/ so the add-on folder is self-contained.
cmake_minimum_required(VERSION 3.18)
project(spharm_tools LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# Instruction set of the build. A release (wheel, extension zip) must run on any CPU a
# Blender runs on: x86-64-v2 (SSE4.2, Blender 4.2's own minimum on x86-64). "native" tunes
# for the building CPU (AVX-512 where it has it) and is for developers' own builds only: a
# module built so dies with an illegal instruction on other CPUs. Empty: the compiler's default.
set(SPHARM_ARCH "x86-64-v2" CACHE STRING "-march= value: x86-64-v2 (portable), native, x86-64-v3, or empty")
# Runtime dispatch for a release: the whole module once per x86-64 level listed (core and
# bindings; Eigen's kernels are templates inlined everywhere, so one level per module rather
# than per function), each as <package>/v2/_native, v3/, v4/; the add-on's loader imports the
# best the CPU runs (addon/spharm_tools/_load_native.py). Set, it replaces SPHARM_ARCH.
set(SPHARM_ISA_LEVELS "" CACHE STRING "x86-64 levels of a multi-level module, e.g. x86-64-v2;x86-64-v3;x86-64-v4")
# The core does not depend on Python: a core-only build of the levels (SPHARM_BUILD_PYTHON=OFF)
# leaves libspharm_core_v2.a ...; a folder of those here links them instead of compiling the
# core again (scripts/package_extension.sh: one core build for every Python's wheel).
set(SPHARM_CORE_PREBUILT "" CACHE PATH "Folder of prebuilt libspharm_core_<level>.a (with SPHARM_ISA_LEVELS)")
option(SPHARM_BUILD_TESTS "Build the GoogleTest units when GTest is found" ON)
option(SPHARM_BUILD_PYTHON "Build the pybind11 module" ON)
set(SPHARM_MODULE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/addon/spharm_tools" CACHE PATH
    "Where an in-tree build places the _native module")

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# CHOLMOD (SuiteSparse) is optional: a supernodal factorisation is several times faster than
# Eigen's simplicial one at 100K+ vertices; without it we fall back to Eigen's.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
find_library(CHOLMOD_LIBRARY cholmod)

# LAPACK is optional too: its Cholesky factors the dense Gram matrix of the direct expansion
# (gram.cpp); OpenBLAS's is multithreaded and faster than Eigen's. Without it, Eigen's LLT.
find_package(LAPACK)

file(GLOB SPHARM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/native/src/*.cpp)

# ducc0 (GPL-2.0-or-later) is optional: its NUFFT-based spherical-harmonic transforms make the
# expansion's fast pass (fast_pass.hpp). scripts/install_deps.sh fetches its PyPI sdist into
# the cache folder below; CMake unpacks it and compiles only the few sources the transforms
# need, into the core itself (so a prebuilt core carries them). Without it the fast pass is
# left out and expand's auto runs the streaming passes.
set(SPHARM_DEPS_CACHE "$ENV{HOME}/.cache/spharm-tools")
if(DEFINED ENV{SPHARM_DEPS_CACHE})
  set(SPHARM_DEPS_CACHE "$ENV{SPHARM_DEPS_CACHE}")
endif()
set(SPHARM_DUCC0_VERSION 0.42.0)
set(SPHARM_DUCC0_SDIST "${SPHARM_DEPS_CACHE}/ducc0-${SPHARM_DUCC0_VERSION}.tar.gz" CACHE FILEPATH
    "ducc0's sdist (scripts/install_deps.sh); absent: no fast expansion pass")
set(SPHARM_DUCC0_SOURCES "")
if(EXISTS "${SPHARM_DUCC0_SDIST}")
  set(ducc0_root "${CMAKE_CURRENT_BINARY_DIR}/ducc0")
  if(NOT EXISTS "${ducc0_root}/ducc0-${SPHARM_DUCC0_VERSION}/src/ducc0/sht/sht.cc")
    file(ARCHIVE_EXTRACT INPUT "${SPHARM_DUCC0_SDIST}" DESTINATION "${ducc0_root}")
  endif()
  set(SPHARM_DUCC0_INCLUDE "${ducc0_root}/ducc0-${SPHARM_DUCC0_VERSION}/src")
  foreach(f sht/sht.cc infra/threading.cc infra/mav.cc infra/string_utils.cc math/gl_integrator.cc
            math/gridding_kernel.cc)
    list(APPEND SPHARM_DUCC0_SOURCES "${SPHARM_DUCC0_INCLUDE}/ducc0/${f}")
  endforeach()
  # Its own optimisation flags (less than -ffast-math: no NaN assumptions); its warnings are not ours.
  set_source_files_properties(${SPHARM_DUCC0_SOURCES} PROPERTIES COMPILE_OPTIONS
    "-O3;-ffp-contract=fast;-fno-math-errno;-fno-trapping-math;-fno-signed-zeros;-w")
  find_package(Threads REQUIRED)
  message(STATUS "spharm: ducc0 ${SPHARM_DUCC0_VERSION} found: ${SPHARM_DUCC0_SDIST} (fast expansion pass)")
else()
  message(STATUS "spharm: ducc0's sdist not found (${SPHARM_DUCC0_SDIST}): no fast expansion pass")
endif()
if(CHOLMOD_INCLUDE_DIR AND CHOLMOD_LIBRARY)
  message(STATUS "spharm: CHOLMOD found: ${CHOLMOD_LIBRARY}")
else()
  message(STATUS "spharm: CHOLMOD not found, using Eigen's simplicial LDLT")
endif()
if(LAPACK_FOUND)
  message(STATUS "spharm: LAPACK found: ${LAPACK_LIBRARIES}")
else()
  message(STATUS "spharm: LAPACK not found, using Eigen's dense Cholesky")
endif()

# The core library `target` at -march=`arch` (empty: the compiler's default), or, with
# `prebuilt` set, that static library built before with the same options.
function(spharm_add_core target arch prebuilt)
  if(prebuilt)
    add_library(${target} STATIC IMPORTED)
    set_target_properties(${target} PROPERTIES IMPORTED_LOCATION ${prebuilt})
    set(scope INTERFACE)
  else()
    add_library(${target} STATIC ${SPHARM_CORE_SOURCES} ${SPHARM_DUCC0_SOURCES})
    # Eigen trips GCC 12's maybe-uninitialized on AVX-512 intrinsics: noise, not ours.
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
    set(scope PUBLIC)
  endif()
  target_include_directories(${target} ${scope} ${CMAKE_CURRENT_SOURCE_DIR}/native/include)
  target_link_libraries(${target} ${scope} Eigen3::Eigen OpenMP::OpenMP_CXX)
  if(arch AND (CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" OR arch STREQUAL "native"))
    target_compile_options(${target} ${scope} -march=${arch})
  endif()
  if(CHOLMOD_INCLUDE_DIR AND CHOLMOD_LIBRARY)
    target_include_directories(${target} ${scope} ${CHOLMOD_INCLUDE_DIR})
    target_link_libraries(${target} ${scope} ${CHOLMOD_LIBRARY})
    target_compile_definitions(${target} ${scope} SPHARM_HAVE_CHOLMOD=1)
  endif()
  if(SPHARM_DUCC0_SOURCES)
    if(NOT prebuilt)
      target_include_directories(${target} SYSTEM PRIVATE ${SPHARM_DUCC0_INCLUDE})
    endif()
    target_link_libraries(${target} ${scope} Threads::Threads)
    target_compile_definitions(${target} ${scope} SPHARM_HAVE_DUCC0=1)
  endif()
  if(LAPACK_FOUND)
    target_link_libraries(${target} ${scope} ${LAPACK_LIBRARIES})
    target_compile_definitions(${target} ${scope} SPHARM_HAVE_LAPACK=1)
  endif()
  message(STATUS "spharm: ${target}: -march=${arch}")
endfunction()

# One core per level, named by its subfolder (v2, v3, v4), or the one core at SPHARM_ARCH.
set(SPHARM_LEVELS "")
if(SPHARM_ISA_LEVELS)
  foreach(arch IN LISTS SPHARM_ISA_LEVELS)
    string(REGEX REPLACE "^x86-64-" "" level "${arch}")
    set(prebuilt "")
    if(SPHARM_CORE_PREBUILT)
      set(prebuilt "${SPHARM_CORE_PREBUILT}/libspharm_core_${level}.a")
    endif()
    spharm_add_core(spharm_core_${level} "${arch}" "${prebuilt}")
    list(APPEND SPHARM_LEVELS ${level})
  endforeach()
else()
  spharm_add_core(spharm_core "${SPHARM_ARCH}" "")
endif()

if(SPHARM_BUILD_PYTHON)
  find_package(Python 3.8 REQUIRED COMPONENTS Interpreter Development.Module)
  if(NOT pybind11_DIR)
    execute_process(COMMAND ${Python_EXECUTABLE} -m pybind11 --cmakedir
                    OUTPUT_VARIABLE pybind11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
  endif()
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB SPHARM_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/native/bindings/*.cpp)
  # spharm_tools for the library's own wheel; spharm_native for the native-only wheel that
  # the Blender extension bundles (packaging/native_wheel).
  set(SPHARM_WHEEL_PACKAGE "spharm_tools" CACHE STRING "Package folder of _native in a wheel")
  # The module `target` on `core`; every level's file is _native.<suffix> (its PyInit name),
  # in the subfolder `level` of the wheel's package.
  function(spharm_add_module target core level)
    pybind11_add_module(${target} ${SPHARM_BINDING_SOURCES})
    target_link_libraries(${target} PRIVATE ${core})
    set_target_properties(${target} PROPERTIES OUTPUT_NAME _native
      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/${level})
    if(SKBUILD)
      install(TARGETS ${target} LIBRARY DESTINATION ${SPHARM_WHEEL_PACKAGE}/${level})
    elseif(NOT level)
      # In-tree build: the module lands beside the Python files of the add-on.
      set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${SPHARM_MODULE_DIR})
    endif()
  endfunction()
  if(SPHARM_ISA_LEVELS)
    foreach(level IN LISTS SPHARM_LEVELS)
      spharm_add_module(_native_${level} spharm_core_${level} ${level})
    endforeach()
  else()
    spharm_add_module(_native spharm_core "")
  endif()
endif()

if(SPHARM_BUILD_TESTS AND NOT SKBUILD AND NOT SPHARM_ISA_LEVELS)
  find_package(GTest QUIET)
  if(GTest_FOUND)
    enable_testing()
    file(GLOB SPHARM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/native/tests/*.cpp)
    add_executable(spharm_gtest ${SPHARM_TEST_SOURCES})
    target_link_libraries(spharm_gtest PRIVATE spharm_core GTest::gtest GTest::gtest_main)
    include(GoogleTest)
    gtest_discover_tests(spharm_gtest)
  else()
    message(STATUS "spharm: GoogleTest not found, C++ units not built")
  endif()
endif()
