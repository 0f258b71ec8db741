cmake_minimum_required(VERSION 3.16)
project(gcf VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

string(COMPARE EQUAL "${CMAKE_SOURCE_DIR}" "${PROJECT_SOURCE_DIR}" GCF_TOP_LEVEL)
option(GCF_BUILD_TOOLS "Build gcf_predict, gcf_bench and gcf_arena_rss" ${GCF_TOP_LEVEL})
option(GCF_BUILD_TESTS "Build the tests (ctest)" ${GCF_TOP_LEVEL})
option(GCF_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(GCF_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

include(cmake/onnxruntime.cmake)

add_library(gcf
  src/contract.cpp
  src/error.cpp
  src/metadata.cpp
  src/model_session.cpp
  src/online.cpp
  src/ort_api.cpp
  src/predictor.cpp
  src/python_format.cpp
  src/track_csv.cpp
  src/track_prediction.cpp
  src/workspace.cpp)
add_library(gcf::gcf ALIAS gcf)
target_include_directories(gcf PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(gcf PUBLIC gcf::onnxruntime)
set_target_properties(gcf PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(gcf PRIVATE -Wall -Wextra -Wpedantic
  # The contract mirrors numpy operation by operation; fused multiply-adds would round differently.
  -ffp-contract=off)

if(GCF_BUILD_TOOLS)
  add_subdirectory(tools)
  add_subdirectory(bench)
endif()
if(GCF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
