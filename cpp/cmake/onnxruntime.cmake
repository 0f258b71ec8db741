# Finds ONNX Runtime and provides the imported target gcf::onnxruntime, in this order:
#   1. -DONNXRUNTIME_ROOT=<dir> with include/ and lib/ (a release tarball for any architecture, or
#      what fetch_onnxruntime.sh puts in third_party/onnxruntime);
#   2. find_package(onnxruntime CONFIG) (an installed ORT with its CMake package);
#   3. pkg-config libonnxruntime (distribution packages).
# GCF_ORT_MODE records which ("bundled", "package", "pkgconfig"): install.cmake copies a bundled
# library and its headers into the prefix, and the installed gcfConfig.cmake finds it there, or
# looks the package up again the same way.
set(ONNXRUNTIME_ROOT "" CACHE PATH "ONNX Runtime root with include/ and lib/ (e.g. onnxruntime-linux-x64-1.x)")

# A new root forgets what was found under the previous one.
if(NOT "${ONNXRUNTIME_ROOT}" STREQUAL "${GCF_ORT_ROOT_SEARCHED}")
  unset(GCF_ORT_INCLUDE_DIR CACHE)
  unset(GCF_ORT_LIBRARY CACHE)
endif()
set(GCF_ORT_ROOT_SEARCHED "${ONNXRUNTIME_ROOT}" CACHE INTERNAL "ONNXRUNTIME_ROOT of the last search")

if(ONNXRUNTIME_ROOT)
  find_path(GCF_ORT_INCLUDE_DIR onnxruntime_cxx_api.h
            PATHS "${ONNXRUNTIME_ROOT}/include" "${ONNXRUNTIME_ROOT}/include/onnxruntime"
            NO_DEFAULT_PATH NO_CMAKE_FIND_ROOT_PATH)
  find_library(GCF_ORT_LIBRARY NAMES onnxruntime PATHS "${ONNXRUNTIME_ROOT}/lib"
               NO_DEFAULT_PATH NO_CMAKE_FIND_ROOT_PATH)
  if(NOT GCF_ORT_INCLUDE_DIR OR NOT GCF_ORT_LIBRARY)
    message(FATAL_ERROR "ONNXRUNTIME_ROOT=${ONNXRUNTIME_ROOT} has no include/onnxruntime_cxx_api.h "
                        "or lib/libonnxruntime.so; point it at an unpacked onnxruntime release or run "
                        "cpp/fetch_onnxruntime.sh")
  endif()
  # The file behind the links (libonnxruntime.so -> .so.1 -> .so.1.x.y): what install copies.
  get_filename_component(GCF_ORT_LIBRARY_FILE "${GCF_ORT_LIBRARY}" REALPATH)
  get_filename_component(GCF_ORT_LIBRARY_NAME "${GCF_ORT_LIBRARY_FILE}" NAME)
  # Every libonnxruntime.so* beside the library that resolves to it (the soname link, the link
  # for the linker): install recreates them as links to the copy.
  get_filename_component(GCF_ORT_LIBRARY_DIR "${GCF_ORT_LIBRARY}" DIRECTORY)
  file(GLOB gcf_ort_candidates "${GCF_ORT_LIBRARY_DIR}/libonnxruntime.so*")
  set(GCF_ORT_LIBRARY_LINKS "")
  foreach(candidate IN LISTS gcf_ort_candidates)
    get_filename_component(resolved "${candidate}" REALPATH)
    get_filename_component(name "${candidate}" NAME)
    if(resolved STREQUAL GCF_ORT_LIBRARY_FILE AND NOT name STREQUAL GCF_ORT_LIBRARY_NAME)
      list(APPEND GCF_ORT_LIBRARY_LINKS "${name}")
    endif()
  endforeach()
  # The soname is the major-version link (libonnxruntime.so.1); made if the root lacks it.
  set(GCF_ORT_SONAME "${GCF_ORT_LIBRARY_NAME}")
  if(GCF_ORT_LIBRARY_NAME MATCHES "^(libonnxruntime\\.so\\.[0-9]+)\\.")
    set(GCF_ORT_SONAME "${CMAKE_MATCH_1}")
  endif()
  list(APPEND GCF_ORT_LIBRARY_LINKS "${GCF_ORT_SONAME}" "libonnxruntime.so")
  list(REMOVE_ITEM GCF_ORT_LIBRARY_LINKS "${GCF_ORT_LIBRARY_NAME}")
  list(REMOVE_DUPLICATES GCF_ORT_LIBRARY_LINKS)

  add_library(gcf::onnxruntime SHARED IMPORTED GLOBAL)
  set_target_properties(gcf::onnxruntime PROPERTIES
    IMPORTED_LOCATION "${GCF_ORT_LIBRARY_FILE}"
    IMPORTED_SONAME "${GCF_ORT_SONAME}"
    INTERFACE_INCLUDE_DIRECTORIES "${GCF_ORT_INCLUDE_DIR}")
  set(GCF_ORT_MODE bundled)
  message(STATUS "onnxruntime: ${GCF_ORT_LIBRARY_FILE} (ONNXRUNTIME_ROOT)")
  return()
endif()

find_package(onnxruntime CONFIG QUIET)
if(TARGET onnxruntime::onnxruntime)
  add_library(gcf::onnxruntime INTERFACE IMPORTED GLOBAL)
  set_target_properties(gcf::onnxruntime PROPERTIES
    INTERFACE_LINK_LIBRARIES onnxruntime::onnxruntime)
  set(GCF_ORT_MODE package)
  message(STATUS "onnxruntime: CMake package in ${onnxruntime_DIR}")
  return()
endif()

find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  pkg_check_modules(GCF_ORT_PC QUIET IMPORTED_TARGET libonnxruntime)
endif()
if(TARGET PkgConfig::GCF_ORT_PC)
  add_library(gcf::onnxruntime INTERFACE IMPORTED GLOBAL)
  set_target_properties(gcf::onnxruntime PROPERTIES
    INTERFACE_LINK_LIBRARIES PkgConfig::GCF_ORT_PC)
  set(GCF_ORT_MODE pkgconfig)
  message(STATUS "onnxruntime: pkg-config libonnxruntime ${GCF_ORT_PC_VERSION}")
  return()
endif()

message(FATAL_ERROR
  "ONNX Runtime not found. Either run cpp/fetch_onnxruntime.sh and configure with "
  "-DONNXRUNTIME_ROOT=${CMAKE_CURRENT_LIST_DIR}/../third_party/onnxruntime, or unpack a release "
  "(https://github.com/microsoft/onnxruntime/releases, onnxruntime-linux-x64-1.x.tgz) and pass "
  "-DONNXRUNTIME_ROOT=/path/to/it, or install a package that provides onnxruntimeConfig.cmake "
  "or libonnxruntime.pc.")
