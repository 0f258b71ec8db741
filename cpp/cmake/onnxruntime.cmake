# Finds ONNX Runtime and provides the target gcf::onnxruntime, in this order:
#   1. -DONNXRUNTIME_ROOT=<dir> with include/ and lib/ (a release tarball, or what
#      fetch_onnxruntime.sh puts in third_party/onnxruntime);
#   2. find_package(onnxruntime CONFIG) (an installed ORT with its CMake package);
#   3. pkg-config libonnxruntime (distribution packages).
set(ONNXRUNTIME_ROOT "" CACHE PATH "ONNX Runtime root with include/ and lib/ (e.g. onnxruntime-linux-x64-1.x)")

if(ONNXRUNTIME_ROOT)
  find_path(GCF_ORT_INCLUDE_DIR onnxruntime_cxx_api.h
            PATHS "${ONNXRUNTIME_ROOT}/include" "${ONNXRUNTIME_ROOT}/include/onnxruntime"
            NO_DEFAULT_PATH)
  find_library(GCF_ORT_LIBRARY NAMES onnxruntime PATHS "${ONNXRUNTIME_ROOT}/lib" NO_DEFAULT_PATH)
  if(NOT GCF_ORT_INCLUDE_DIR OR NOT GCF_ORT_LIBRARY)
    message(FATAL_ERROR "ONNXRUNTIME_ROOT=${ONNXRUNTIME_ROOT} has no include/onnxruntime_cxx_api.h "
                        "or lib/libonnxruntime.so; point it at an unpacked onnxruntime release or run "
                        "cpp/fetch_onnxruntime.sh")
  endif()
  add_library(gcf_onnxruntime SHARED IMPORTED GLOBAL)
  set_target_properties(gcf_onnxruntime PROPERTIES
    IMPORTED_LOCATION "${GCF_ORT_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${GCF_ORT_INCLUDE_DIR}")
  add_library(gcf::onnxruntime ALIAS gcf_onnxruntime)
  message(STATUS "onnxruntime: ${GCF_ORT_LIBRARY} (ONNXRUNTIME_ROOT)")
  return()
endif()

find_package(onnxruntime CONFIG QUIET)
if(TARGET onnxruntime::onnxruntime)
  add_library(gcf_onnxruntime INTERFACE)
  target_link_libraries(gcf_onnxruntime INTERFACE onnxruntime::onnxruntime)
  add_library(gcf::onnxruntime ALIAS gcf_onnxruntime)
  message(STATUS "onnxruntime: CMake package in ${onnxruntime_DIR}")
  return()
endif()

find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  pkg_check_modules(GCF_ORT_PC QUIET IMPORTED_TARGET libonnxruntime)
endif()
if(TARGET PkgConfig::GCF_ORT_PC)
  add_library(gcf_onnxruntime INTERFACE)
  target_link_libraries(gcf_onnxruntime INTERFACE PkgConfig::GCF_ORT_PC)
  add_library(gcf::onnxruntime ALIAS gcf_onnxruntime)
  message(STATUS "onnxruntime: pkg-config libonnxruntime ${GCF_ORT_PC_VERSION}")
  return()
endif()

message(FATAL_ERROR
  "ONNX Runtime not found. Either run cpp/fetch_onnxruntime.sh and configure with "
  "-DONNXRUNTIME_ROOT=${CMAKE_CURRENT_LIST_DIR}/../third_party/onnxruntime, or unpack a release "
  "(https://github.com/microsoft/onnxruntime/releases, onnxruntime-linux-x64-1.x.tgz) and pass "
  "-DONNXRUNTIME_ROOT=/path/to/it, or install a package that provides onnxruntimeConfig.cmake "
  "or libonnxruntime.pc.")
