# `cmake --install <build> --prefix P`: the library, its headers (with the generated
# <gcf/version.hpp>), gcf_predict and gcf_bench (with GCF_BUILD_TOOLS), the exported targets
# (gcf::gcf) with gcfConfig.cmake + gcfConfigVersion.cmake, and gcf.pc. A bundled onnxruntime
# (ONNXRUNTIME_ROOT) is copied along: the library and its links into P/lib, the headers into
# P/include/onnxruntime, so that P is complete and depends on no Python environment.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(GCF_INSTALL_CMAKEDIR "${CMAKE_INSTALL_LIBDIR}/cmake/gcf")
set(GCF_INSTALL_LIBDIR "${CMAKE_INSTALL_LIBDIR}")
set(GCF_ORT_INSTALL_INCLUDEDIR "${CMAKE_INSTALL_INCLUDEDIR}/onnxruntime")

# Installed binaries find the libraries beside them: RUNPATH $ORIGIN/<bin to lib>, never a build
# or Python path.
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}" OR IS_ABSOLUTE "${CMAKE_INSTALL_BINDIR}")
  set(GCF_INSTALL_RPATH "${CMAKE_INSTALL_FULL_LIBDIR}")
else()
  file(RELATIVE_PATH gcf_bin_to_lib "/${CMAKE_INSTALL_BINDIR}" "/${CMAKE_INSTALL_LIBDIR}")
  set(GCF_INSTALL_RPATH "$ORIGIN/${gcf_bin_to_lib}")
endif()

target_include_directories(gcf PUBLIC "$<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>")
set_target_properties(gcf PROPERTIES EXPORT_NAME gcf INSTALL_RPATH "$ORIGIN")
install(TARGETS gcf EXPORT gcfTargets
        ARCHIVE DESTINATION "${CMAKE_INSTALL_LIBDIR}"
        LIBRARY DESTINATION "${CMAKE_INSTALL_LIBDIR}"
        RUNTIME DESTINATION "${CMAKE_INSTALL_BINDIR}")
install(DIRECTORY include/gcf DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}"
        FILES_MATCHING PATTERN "*.hpp")
install(FILES "${GCF_GENERATED_INCLUDE_DIR}/gcf/version.hpp"
        DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}/gcf")
if(GCF_BUILD_TOOLS)
  set_target_properties(gcf_predict gcf_bench PROPERTIES INSTALL_RPATH "${GCF_INSTALL_RPATH}")
  install(TARGETS gcf_predict gcf_bench RUNTIME DESTINATION "${CMAKE_INSTALL_BINDIR}")
endif()

# onnxruntime: a bundled library is copied (the file, then its soname and linker links to the
# copy); a package or pkg-config onnxruntime stays where it is and is looked up again.
set(GCF_PC_REQUIRES "")
set(GCF_PC_ORT_CFLAGS "")
set(GCF_PC_ORT_LIBS "-lonnxruntime")
if(GCF_ORT_MODE STREQUAL "bundled")
  install(FILES "${GCF_ORT_LIBRARY_FILE}" DESTINATION "${CMAKE_INSTALL_LIBDIR}"
          PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE
                      WORLD_READ WORLD_EXECUTE)
  configure_file("${CMAKE_CURRENT_LIST_DIR}/install_links.cmake.in"
                 "${CMAKE_CURRENT_BINARY_DIR}/gcf_install_ort_links.cmake" @ONLY)
  install(SCRIPT "${CMAKE_CURRENT_BINARY_DIR}/gcf_install_ort_links.cmake")
  install(DIRECTORY "${GCF_ORT_INCLUDE_DIR}/" DESTINATION "${GCF_ORT_INSTALL_INCLUDEDIR}"
          FILES_MATCHING PATTERN "*.h")
  set(GCF_PC_ORT_CFLAGS "-I\${includedir}/onnxruntime")
elseif(GCF_ORT_MODE STREQUAL "pkgconfig")
  set(GCF_PC_REQUIRES "Requires: libonnxruntime")
  set(GCF_PC_ORT_LIBS "")
endif()

install(EXPORT gcfTargets NAMESPACE gcf:: DESTINATION "${GCF_INSTALL_CMAKEDIR}")
configure_package_config_file("${CMAKE_CURRENT_LIST_DIR}/gcfConfig.cmake.in"
  "${CMAKE_CURRENT_BINARY_DIR}/gcfConfig.cmake"
  INSTALL_DESTINATION "${GCF_INSTALL_CMAKEDIR}"
  PATH_VARS GCF_INSTALL_LIBDIR GCF_ORT_INSTALL_INCLUDEDIR)
# 0.x: a new minor version may break the API (semantic versioning), so a request for 0.2 takes
# 0.2.y only; from 1.0 on, any version of the same major that is not older.
if(PROJECT_VERSION_MAJOR EQUAL 0)
  set(GCF_COMPATIBILITY SameMinorVersion)
else()
  set(GCF_COMPATIBILITY SameMajorVersion)
endif()
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/gcfConfigVersion.cmake"
  VERSION "${PROJECT_VERSION}" COMPATIBILITY ${GCF_COMPATIBILITY})
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/gcfConfig.cmake"
              "${CMAKE_CURRENT_BINARY_DIR}/gcfConfigVersion.cmake"
        DESTINATION "${GCF_INSTALL_CMAKEDIR}")

# pkg-config: paths relative to the .pc file, so that the prefix may move (and --prefix works).
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}")
  set(GCF_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
  set(GCF_PC_LIBDIR "${CMAKE_INSTALL_LIBDIR}")
else()
  file(RELATIVE_PATH gcf_pc_to_prefix "/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/")
  string(REGEX REPLACE "/$" "" gcf_pc_to_prefix "${gcf_pc_to_prefix}")
  set(GCF_PC_PREFIX "\${pcfiledir}/${gcf_pc_to_prefix}")
  set(GCF_PC_LIBDIR "\${prefix}/${CMAKE_INSTALL_LIBDIR}")
endif()
if(IS_ABSOLUTE "${CMAKE_INSTALL_INCLUDEDIR}")
  set(GCF_PC_INCLUDEDIR "${CMAKE_INSTALL_INCLUDEDIR}")
else()
  set(GCF_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
endif()
configure_file("${CMAKE_CURRENT_LIST_DIR}/gcf.pc.in" "${CMAKE_CURRENT_BINARY_DIR}/gcf.pc" @ONLY)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/gcf.pc" DESTINATION "${CMAKE_INSTALL_LIBDIR}/pkgconfig")
