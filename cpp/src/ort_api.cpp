#include "ort_api.hpp"

#include "gcf/error.hpp"

namespace gcf::detail {

void require_ort_api() {
    const OrtApiBase* base = OrtGetApiBase();
    if (base->GetApi(ORT_API_VERSION) == nullptr) {
        throw Error("the onnxruntime library " + std::string(base->GetVersionString()) +
                    " is older than the headers gcf was built with (C API version " +
                    std::to_string(ORT_API_VERSION) + ")");
    }
}

std::string first_line(const char* message) {
    const std::string text = message ? message : "";
    return text.substr(0, text.find('\n'));
}

}  // namespace gcf::detail
