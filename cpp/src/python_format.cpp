#include "python_format.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <string>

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
    // Shortest round-trip digits, then Python's layout: fixed for exponents -4..15 (with ".0"
    // when integral), otherwise d.ddde+XX.
    char buf[64];
    const auto res = std::to_chars(buf, buf + sizeof buf, value, std::chars_format::scientific);
    const std::string sci(buf, res.ptr);
    const std::size_t e = sci.find('e');
    const bool negative = sci[0] == '-';
    std::string digits;
    for (std::size_t i = negative ? 1 : 0; i < e; ++i) {
        if (sci[i] != '.') digits += sci[i];
    }
    const int exp = std::stoi(sci.substr(e + 1));
    std::string out = negative ? "-" : "";
    if (exp >= -4 && exp < 16) {
        if (exp < 0) {
            out += "0." + std::string(static_cast<std::size_t>(-exp - 1), '0') + digits;
        } else {
            const std::size_t whole = static_cast<std::size_t>(exp) + 1;
            if (digits.size() < whole) digits.append(whole - digits.size(), '0');
            const std::string frac = digits.substr(whole);
            out += digits.substr(0, whole) + "." + (frac.empty() ? "0" : frac);
        }
        return out;
    }
    out += digits.substr(0, 1) + (digits.size() > 1 ? "." + digits.substr(1) : "");
    const int mag = exp < 0 ? -exp : exp;
    return out + (exp < 0 ? "e-" : "e+") + (mag < 10 ? "0" : "") + std::to_string(mag);
}

std::string one_line(std::string_view text) {
    std::string out;
    char buf[16];
    for (std::size_t i = 0; i < text.size();) {
        const auto c = static_cast<unsigned char>(text[i]);
        if (c >= 0x20 && c < 0x7f) {
            out += static_cast<char>(c);
            ++i;
            continue;
        }
        if (c < 0x80) {
            ++i;
            if (c == '\t' || c == '\n' || c == '\r') {
                out += c == '\t' ? "\\t" : c == '\n' ? "\\n" : "\\r";
            } else {
                std::snprintf(buf, sizeof buf, "\\x%02x", c);
                out += buf;
            }
            continue;
        }
        // A UTF-8 sequence (the readers validated it); a stray byte is escaped alone.
        const std::size_t len = c >= 0xF0 ? 4 : c >= 0xE0 ? 3 : c >= 0xC0 ? 2 : 1;
        unsigned code = len == 1 ? c : c & (0x3F >> (len - 1));
        for (std::size_t k = 1; k < len && i + k < text.size(); ++k)
            code = (code << 6) | (static_cast<unsigned char>(text[i + k]) & 0x3F);
        i += len;
        std::snprintf(buf, sizeof buf,
                      code <= 0xFF ? "\\x%02x" : code <= 0xFFFF ? "\\u%04x" : "\\U%08x", code);
        out += buf;
    }
    return out;
}

std::string py_g(double value) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%g", value);
    return buf;
}

}  // namespace gcf::detail
