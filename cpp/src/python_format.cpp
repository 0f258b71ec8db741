#include "python_format.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>

namespace gcf::detail {

std::string py_repr(std::string_view text) {
    // Python prefers single quotes and switches to double quotes when that avoids escaping.
    const bool has_single = text.find('\'') != std::string_view::npos;
    const bool has_double = text.find('"') != std::string_view::npos;
    const char quote = (has_single && !has_double) ? '"' : '\'';
    std::string out(1, quote);
    for (const char c : text) {
        if (c == '\\' || c == quote) out += '\\';
        out += c;
    }
    return out + quote;
}

std::string py_repr(const std::vector<std::string>& items) {
    std::string out = "[";
    for (std::size_t i = 0; i < items.size(); ++i) out += (i ? ", " : "") + py_repr(items[i]);
    return out + "]";
}

std::string py_str(double value) {
    if (std::isnan(value)) return "nan";
    if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
    char buf[64];
    const auto res = std::to_chars(buf, buf + sizeof buf, value);  // shortest round trip, like repr
    std::string out(buf, res.ptr);
    if (out.find_first_of(".eninf") == std::string::npos) out += ".0";
    return out;
}

std::string py_g(double value) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%g", value);
    return buf;
}

}  // namespace gcf::detail
