# Tests. Model-based ones use the shipped export and assert relations, never one model's numbers.
set(GCF_MODEL "${PROJECT_SOURCE_DIR}/../runtime/src/gcf_rt/models/gcf_synth.onnx"
    CACHE FILEPATH "ONNX model the tests run on (the shipped export)")
set(GCF_SAMPLE_CSV "${PROJECT_SOURCE_DIR}/../runtime/src/gcf_rt/data/sample_tracks.csv"
    CACHE FILEPATH "Track CSV for the online and parity tests")
find_program(GCF_PYTHON_DEFAULT NAMES python3 python)
set(GCF_PYTHON "${GCF_PYTHON_DEFAULT}" CACHE FILEPATH "Python with gcf_rt installed, for the parity test")
if(NOT EXISTS "${GCF_MODEL}")
  message(WARNING "GCF_MODEL=${GCF_MODEL} does not exist yet; the model tests will fail until it does")
endif()

add_library(gcf_test_main OBJECT test_main.cpp)
target_link_libraries(gcf_test_main PUBLIC gcf::gcf)

# Library tests: also run under ASan/UBSan (label "library").
set(sample_arg "")
if(EXISTS "${GCF_SAMPLE_CSV}")
  set(sample_arg "${GCF_SAMPLE_CSV}")
endif()
foreach(name contract_test predictor_test threads_test online_test arena_test)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE gcf_test_main gcf::gcf)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
endforeach()
add_test(NAME contract COMMAND contract_test)
add_test(NAME predictor COMMAND predictor_test "${GCF_MODEL}")
add_test(NAME threads COMMAND threads_test "${GCF_MODEL}")
add_test(NAME online COMMAND online_test "${GCF_MODEL}" ${sample_arg})
add_test(NAME arena COMMAND arena_test "${GCF_MODEL}")
add_test(NAME cli_errors COMMAND "${CMAKE_COMMAND}" -DGCF_PREDICT=$<TARGET_FILE:gcf_predict>
         -DMODEL=${GCF_MODEL} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/cli_errors
         -P "${CMAKE_CURRENT_SOURCE_DIR}/cli_errors.cmake")
set_tests_properties(contract predictor threads online arena cli_errors PROPERTIES LABELS library)

# Counts heap allocations by replacing operator new, so only without the sanitizers.
if(NOT GCF_SANITIZE)
  add_executable(allocation_test allocation_test.cpp)
  target_link_libraries(allocation_test PRIVATE gcf_test_main gcf::gcf)
  add_test(NAME steady_state_allocations COMMAND allocation_test "${GCF_MODEL}")
endif()

# gcf_predict against committed goldens written by the Python CLI: needs no Python.
add_executable(gcf_csv_compare compare_csv.cpp)
add_test(NAME golden COMMAND "${CMAKE_COMMAND}" -DGCF_PREDICT=$<TARGET_FILE:gcf_predict>
         -DCOMPARE=$<TARGET_FILE:gcf_csv_compare> -DMODEL=${GCF_MODEL} -DSAMPLE=${GCF_SAMPLE_CSV}
         -DGOLDEN=${CMAKE_CURRENT_SOURCE_DIR}/golden -DWORK=${CMAKE_CURRENT_BINARY_DIR}/golden
         -P "${CMAKE_CURRENT_SOURCE_DIR}/golden_check.cmake")
set_tests_properties(golden PROPERTIES SKIP_REGULAR_EXPRESSION "SKIPPED:")

# gcf_predict against `gcf-rt predict`, row by row (skipped while gcf_rt has no predict CLI).
add_test(NAME parity COMMAND "${GCF_PYTHON}" "${CMAKE_CURRENT_SOURCE_DIR}/parity.py"
         --cpp $<TARGET_FILE:gcf_predict> --model "${GCF_MODEL}" --sample "${GCF_SAMPLE_CSV}"
         --work "${CMAKE_CURRENT_BINARY_DIR}/parity")
set_tests_properties(parity PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)

# Both CLIs on seeded hostile tables (runtime/tests/test_rt_cli_fuzz.py; GCF_FUZZ_COUNT for more).
add_test(NAME fuzz COMMAND "${GCF_PYTHON}" -m pytest -q -p no:cacheprovider
         "${PROJECT_SOURCE_DIR}/../runtime/tests/test_rt_cli_fuzz.py"
         WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}/..")
set_tests_properties(fuzz PROPERTIES TIMEOUT 600
                     ENVIRONMENT "GCF_PREDICT=$<TARGET_FILE:gcf_predict>;GCF_RT_TEST_MODEL=${GCF_MODEL}")

# The temperature inside the graph, as the C++ CLI applies it (tests/test_calibration.py; pytest
# skips it before gcf_predict is built, so ctest runs it against the build).
add_test(NAME calibration COMMAND "${GCF_PYTHON}" -m pytest -q -p no:cacheprovider
         "${PROJECT_SOURCE_DIR}/../tests/test_calibration.py" -k cpp
         WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}/..")
set_tests_properties(calibration PROPERTIES TIMEOUT 600
                     ENVIRONMENT "GCF_PREDICT=$<TARGET_FILE:gcf_predict>")
