// The one place that includes ONNX Runtime's C++ API, with the version guard.
#pragma once

#include <onnxruntime_cxx_api.h>

#include <string>

// Oldest C API this code compiles against: the *Allocated name/metadata getters (ORT 1.13).
#if !defined(ORT_API_VERSION) || ORT_API_VERSION < 13
#error "gcf needs ONNX Runtime headers 1.13 or newer (ORT_API_VERSION >= 13)"
#endif

namespace gcf::detail {

// Throws gcf::Error when the loaded libonnxruntime cannot serve the API version of the headers
// (a newer library serves older API versions, so only an older library fails here).
void require_ort_api();

// First line of an ONNX Runtime message, for one-line errors.
std::string first_line(const char* message);

}  // namespace gcf::detail
