#!/usr/bin/env bash
# CI entry point for the C++ runtime: fetch ONNX Runtime, build and test (Release), then rebuild
# with AddressSanitizer + UndefinedBehaviorSanitizer and run the library tests again.
#
# Environment: PYTHON (interpreter with onnxruntime and gcf_rt; default python3), GCF_MODEL (model
# the tests use; default the shipped runtime/src/gcf_rt/models/gcf_synth.onnx), JOBS.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
PYTHON=${PYTHON:-python3}
JOBS=${JOBS:-$(nproc)}
ORT_ROOT="$HERE/third_party/onnxruntime"
model_arg=()
if [[ -n "${GCF_MODEL:-}" ]]; then model_arg=(-DGCF_MODEL="$GCF_MODEL"); fi

run() {
    echo "+ $*" >&2
    "$@"
}

run env PYTHON="$PYTHON" "$HERE/fetch_onnxruntime.sh"

run cmake -S "$HERE" -B "$HERE/build" -DCMAKE_BUILD_TYPE=Release -DONNXRUNTIME_ROOT="$ORT_ROOT" \
    -DGCF_PYTHON="$(command -v "$PYTHON")" "${model_arg[@]}"
run cmake --build "$HERE/build" -j "$JOBS"
run ctest --test-dir "$HERE/build" --output-on-failure

# Leak detection stays on (detect_leaks=1): with ORT 1.32 LeakSanitizer finds nothing in
# onnxruntime's own allocations (its globals stay reachable, the Env and Session die with the
# Predictor), so any report is ours. Should a future ORT leak at exit, suppress it by library
# (LSAN_OPTIONS=suppressions=...: leak:libonnxruntime) rather than turning detection off.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1}
run cmake -S "$HERE" -B "$HERE/build-asan" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGCF_SANITIZE=ON \
    -DONNXRUNTIME_ROOT="$ORT_ROOT" -DGCF_PYTHON="$(command -v "$PYTHON")" "${model_arg[@]}"
run cmake --build "$HERE/build-asan" -j "$JOBS"
run ctest --test-dir "$HERE/build-asan" --output-on-failure -L library

echo "build_and_test: all passed" >&2
