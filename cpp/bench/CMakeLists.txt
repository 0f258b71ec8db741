# Measurement programs beside gcf_bench: peak memory per arena setting.
add_executable(gcf_arena_rss gcf_arena_rss.cpp)
target_link_libraries(gcf_arena_rss PRIVATE gcf::gcf)
# The tests' synthetic walkers, so that both measure the same scenes.
target_include_directories(gcf_arena_rss PRIVATE "${PROJECT_SOURCE_DIR}/tests")
target_compile_options(gcf_arena_rss PRIVATE -Wall -Wextra -Wpedantic)
