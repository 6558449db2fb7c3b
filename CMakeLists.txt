cmake_minimum_required(VERSION 3.22)
project(swgraph LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(SWGRAPH_BUILD_TESTS "Build the C++ tests (GoogleTest, run by ctest)" OFF)
# pip builds the module on the machine that runs it, so by default it is compiled for that machine's
# processor (AVX2 and FMA where it has them: the render benchmark's frame 8% faster on the development VM).
# Off for a build meant to run on other machines (a wheel, a package).
option(SWGRAPH_NATIVE_ARCH "Compile for this machine's processor (-march=native)" ON)
if(SWGRAPH_NATIVE_ARCH)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native SWGRAPH_COMPILER_HAS_MARCH_NATIVE)
  if(SWGRAPH_COMPILER_HAS_MARCH_NATIVE)
    add_compile_options(-march=native)
  endif()
endif()

find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d video)
find_package(OpenImageIO REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
# Debian installs a broken OpenColorIO CMake config in /usr/share/cmake (its include path
# resolves to /include), so use its pkg-config file.
pkg_check_modules(OCIO REQUIRED IMPORTED_TARGET OpenColorIO)
find_package(Threads REQUIRED)
find_package(Ceres REQUIRED)
pkg_check_modules(YAMLCPP REQUIRED IMPORTED_TARGET yaml-cpp)

# The engine and the nodes: one static library the module and the tests link.
add_library(swgraph_core STATIC
  graph/hash.cpp graph/value.cpp graph/param.cpp graph/node.cpp graph/cache.cpp graph/fileio.cpp graph/engine.cpp graph/run_plan.cpp graph/run_keys.cpp graph/run_values.cpp graph/run_schedule.cpp
  nodes/common/color.cpp nodes/common/pixels.cpp nodes/common/filepattern.cpp nodes/common/registration.cpp
  nodes/common/skeleton.cpp nodes/common/keypoints.cpp nodes/common/least_squares.cpp nodes/common/tracker.cpp nodes/track.cpp nodes/framehold.cpp nodes/propagate.cpp
  nodes/common/flow.cpp nodes/motion.cpp
  nodes/common/matting.cpp nodes/matte_prior.cpp nodes/common/contour.cpp nodes/spline_refine.cpp nodes/warp.cpp
  nodes/read.cpp nodes/write.cpp nodes/over.cpp nodes/premult.cpp nodes/checkerboard.cpp nodes/register_bg.cpp nodes/mosaic.cpp nodes/register.cpp)
# Image-based rendering (paper section 3).
target_sources(swgraph_core PRIVATE nodes/common/ibr.cpp nodes/trifocal_transfer.cpp nodes/common/holes.cpp nodes/hole_fill.cpp
  nodes/layer_merge.cpp nodes/video_layer.cpp)
target_sources(swgraph_core PRIVATE nodes/depth_paint.cpp nodes/common/paint.cpp)
target_include_directories(swgraph_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(swgraph_core PUBLIC ${OpenCV_LIBS} OpenImageIO::OpenImageIO PkgConfig::OCIO
                      PkgConfig::XXHASH PkgConfig::YAMLCPP Ceres::ceres Threads::Threads)
target_compile_options(swgraph_core PRIVATE -Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers)

if(SKBUILD OR SWGRAPH_BUILD_PYTHON)
  find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE python/bindings.cpp python/bindings_lab.cpp)
  target_link_libraries(_core PRIVATE swgraph_core)
  # The matting benchmark's baseline, cv::alphamat::infoFlow: the PyPI cv2 wheels are built without it.
  find_package(OpenCV QUIET COMPONENTS alphamat)
  if(OpenCV_alphamat_FOUND OR TARGET opencv_alphamat)
    target_link_libraries(_core PRIVATE opencv_alphamat)
    target_compile_definitions(_core PRIVATE SWGRAPH_HAVE_ALPHAMAT)
  endif()
  install(TARGETS _core LIBRARY DESTINATION swgraph)
endif()

if(SWGRAPH_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  file(GLOB SWGRAPH_CPP_TESTS CONFIGURE_DEPENDS tests/cpp/*.cpp)
  add_executable(swgraph_tests ${SWGRAPH_CPP_TESTS})
  target_link_libraries(swgraph_tests PRIVATE swgraph_core GTest::gtest GTest::gtest_main)
  target_compile_definitions(swgraph_tests PRIVATE SWGRAPH_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  include(GoogleTest)
  gtest_discover_tests(swgraph_tests)
endif()
