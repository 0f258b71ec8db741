# A parent project that embeds cpp/ with add_subdirectory, for subproject_check.cmake.
cmake_minimum_required(VERSION 3.16)
project(gcf_parent LANGUAGES CXX)
option(PARENT_WITH_GCF "add_subdirectory(cpp)" OFF)
if(PARENT_WITH_GCF)
  add_subdirectory("${GCF_CPP_DIR}" gcf)
  add_executable(parent_app main.cpp)
  target_link_libraries(parent_app PRIVATE gcf::gcf)
endif()
