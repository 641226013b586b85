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
add_library(spharm_core STATIC ${SPHARM_CORE_SOURCES})
target_include_directories(spharm_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/native/include)
target_link_libraries(spharm_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
# Eigen trips GCC 12's maybe-uninitialized on AVX-512 intrinsics: noise, not ours.
target_compile_options(spharm_core PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
if(SPHARM_ARCH AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_compile_options(spharm_core PUBLIC -march=${SPHARM_ARCH})
elseif(SPHARM_ARCH STREQUAL "native")
  target_compile_options(spharm_core PUBLIC -march=native)
endif()
message(STATUS "spharm: -march=${SPHARM_ARCH}")
if(CHOLMOD_INCLUDE_DIR AND CHOLMOD_LIBRARY)
  message(STATUS "spharm: CHOLMOD found: ${CHOLMOD_LIBRARY}")
  target_include_directories(spharm_core PUBLIC ${CHOLMOD_INCLUDE_DIR})
  target_link_libraries(spharm_core PUBLIC ${CHOLMOD_LIBRARY})
  target_compile_definitions(spharm_core PUBLIC SPHARM_HAVE_CHOLMOD=1)
else()
  message(STATUS "spharm: CHOLMOD not found, using Eigen's simplicial LDLT")
endif()

if(LAPACK_FOUND)
  message(STATUS "spharm: LAPACK found: ${LAPACK_LIBRARIES}")
  target_link_libraries(spharm_core PUBLIC ${LAPACK_LIBRARIES})
  target_compile_definitions(spharm_core PUBLIC SPHARM_HAVE_LAPACK=1)
else()
  message(STATUS "spharm: LAPACK not found, using Eigen's dense Cholesky")
endif()

if(SPHARM_BUILD_PYTHON)
  find_package(Python 3.8 REQUIRED COMPONENTS Interpreter Development.Module)
  if(NOT pybind11_DIR)
    execute_process(COMMAND ${Python_EXECUTABLE} -m pybind11 --cmakedir
                    OUTPUT_VARIABLE pybind11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
  endif()
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB SPHARM_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/native/bindings/*.cpp)
  pybind11_add_module(_native ${SPHARM_BINDING_SOURCES})
  target_link_libraries(_native PRIVATE spharm_core)
  if(SKBUILD)
    # spharm_tools for the library's own wheel; spharm_native for the native-only wheel that
    # the Blender extension bundles (packaging/native_wheel).
    set(SPHARM_WHEEL_PACKAGE "spharm_tools" CACHE STRING "Package folder of _native in a wheel")
    install(TARGETS _native LIBRARY DESTINATION ${SPHARM_WHEEL_PACKAGE})
  else()
    # In-tree build: the module lands beside the Python files of the add-on.
    set_target_properties(_native PROPERTIES
      LIBRARY_OUTPUT_DIRECTORY ${SPHARM_MODULE_DIR})
  endif()
endif()

if(SPHARM_BUILD_TESTS AND NOT SKBUILD)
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
