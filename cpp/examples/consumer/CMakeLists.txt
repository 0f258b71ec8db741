# A program that uses an installed gcf, as any other project would:
#   cmake -S cpp/examples/consumer -B build-consumer -DCMAKE_PREFIX_PATH=<gcf prefix>
#   cmake --build build-consumer && build-consumer/gcf_consumer model.onnx
cmake_minimum_required(VERSION 3.16)
project(gcf_consumer LANGUAGES CXX)

find_package(gcf CONFIG REQUIRED)

add_executable(gcf_consumer main.cpp)
target_link_libraries(gcf_consumer PRIVATE gcf::gcf)
