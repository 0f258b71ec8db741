#!/usr/bin/env bash
# CI entry point for the C++ runtime: fetch ONNX Runtime, build and test (Release), install into
# a fresh prefix and build the example consumer against it alone, then rebuild with
# AddressSanitizer + UndefinedBehaviorSanitizer and run the library tests again.
#
# Environment: PYTHON (interpreter with onnxruntime and gcf_rt; default python3), GCF_MODEL (model
# the tests use; default the gcf_rt registry's 'highway' model, which CMake asks for), JOBS.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
PYTHON=${PYTHON:-python3}
JOBS=${JOBS:-$(nproc)}
ORT_ROOT="$HERE/third_party/onnxruntime"
VERSION_FILE=${GCF_VERSION_FILE:-$HERE/../runtime/src/gcf_rt/VERSION}
model_arg=()
if [[ -n "${GCF_MODEL:-}" ]]; then model_arg=(-DGCF_MODEL="$GCF_MODEL"); fi

run() {
    echo "+ $*" >&2
    "$@"
}
fail() {
    echo "build_and_test: FAILED: $*" >&2
    exit 1
}

run env PYTHON="$PYTHON" "$HERE/fetch_onnxruntime.sh"

run cmake -S "$HERE" -B "$HERE/build" -DCMAKE_BUILD_TYPE=Release -DONNXRUNTIME_ROOT="$ORT_ROOT" \
    -DGCF_PYTHON="$(command -v "$PYTHON")" "${model_arg[@]}"
run cmake --build "$HERE/build" -j "$JOBS"
run ctest --test-dir "$HERE/build" --output-on-failure
# The model the tests ran on (GCF_MODEL or the registry's answer at configure time).
MODEL=$(head -n1 "$HERE/build/tests/test_model.txt")
[[ -f "$MODEL" ]] || fail "no test model ($HERE/build/tests/test_model.txt says '$MODEL')"

# Install into a fresh prefix; build the consumer against it with CMAKE_PREFIX_PATH alone.
PREFIX="$HERE/build/prefix"
rm -rf "$PREFIX" "$HERE/build/consumer"
run cmake --install "$HERE/build" --prefix "$PREFIX"
run cmake -S "$HERE/examples/consumer" -B "$HERE/build/consumer" -DCMAKE_PREFIX_PATH="$PREFIX"
run cmake --build "$HERE/build/consumer" -j "$JOBS"
run "$HERE/build/consumer/gcf_consumer" "$MODEL"

# Nothing installed or built against the prefix may load a library from a Python environment,
# and onnxruntime comes from the prefix's own copy.
for binary in "$HERE/build/consumer/gcf_consumer" "$PREFIX/bin/gcf_predict" "$PREFIX/bin/gcf_bench"; do
    echo "+ ldd $binary" >&2
    libs=$(ldd "$binary")
    echo "$libs" >&2
    if echo "$libs" | grep -Ei '\.venv|site-packages|python' >&2; then
        fail "$binary resolves a library from a Python environment"
    fi
    if echo "$libs" | grep 'not found' >&2; then fail "$binary has unresolved libraries"; fi
    ort=$(echo "$libs" | sed -n 's/^[[:space:]]*libonnxruntime\.so\.1 => \([^ ]*\) .*/\1/p')
    [[ -n "$ort" && "$(realpath "$ort")" == "$(realpath "$PREFIX/lib")"/* ]] \
        || fail "$binary loads onnxruntime from '$ort', not from $PREFIX/lib"
done
echo "build_and_test: ldd: no library from a Python environment; onnxruntime from $PREFIX/lib" >&2

want="gcf_predict $(head -n1 "$VERSION_FILE")"
got=$(run "$PREFIX/bin/gcf_predict" --version)
echo "$got" >&2
[[ "$got" == "$want" ]] || fail "gcf_predict --version printed '$got', expected '$want'"

if command -v pkg-config >/dev/null; then
    export PKG_CONFIG_PATH="$PREFIX/lib/pkgconfig"
    flags=$(run pkg-config --cflags --libs gcf) || fail "pkg-config --cflags --libs gcf"
    echo "$flags" >&2
    pc_version=$(pkg-config --modversion gcf)
    [[ "$pc_version" == "$(head -n1 "$VERSION_FILE")" ]] || fail "gcf.pc has version $pc_version"
    # The same consumer, compiled with pkg-config's flags alone (plus the rpath a user adds).
    # shellcheck disable=SC2046,SC2086
    run "${CXX:-c++}" -std=c++17 -O1 "$HERE/examples/consumer/main.cpp" -o "$HERE/build/consumer/gcf_consumer_pc" \
        $flags -Wl,-rpath,"$(pkg-config --variable=libdir gcf)"
    run "$HERE/build/consumer/gcf_consumer_pc" "$MODEL"
    unset PKG_CONFIG_PATH
else
    echo "build_and_test: pkg-config is not installed; skipping the gcf.pc check" >&2
fi

# Leak detection stays on (detect_leaks=1): with ORT 1.32 LeakSanitizer finds nothing in
# onnxruntime's own allocations (its globals stay reachable, the Env and Session die with the
# Predictor), so any report is ours. Should a future ORT leak at exit, suppress it by library
# (LSAN_OPTIONS=suppressions=...: leak:libonnxruntime) rather than turning detection off.
# This build runs without Python (GCF_PYTHON_TESTS=OFF, the model given), as on a target board.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1}
run cmake -S "$HERE" -B "$HERE/build-asan" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGCF_SANITIZE=ON \
    -DONNXRUNTIME_ROOT="$ORT_ROOT" -DGCF_PYTHON_TESTS=OFF -DGCF_MODEL="$MODEL"
run cmake --build "$HERE/build-asan" -j "$JOBS"
run ctest --test-dir "$HERE/build-asan" --output-on-failure -L library

echo "build_and_test: all passed" >&2
