#include "gcf/metadata.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <optional>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf {
namespace {

constexpr const char* kVariants[] = {"base", "g-mae", "g-hid", "gcf"};
// Shapes above this are not a trajectory model; refusing them keeps buffer sizes sane.
constexpr long long kMaxDimension = 1 << 16;

std::string_view trim(std::string_view s) {
    const auto space = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
    while (!s.empty() && space(s.front())) s.remove_prefix(1);
    while (!s.empty() && space(s.back())) s.remove_suffix(1);
    return s;
}

// JSON number, plus the NaN/Infinity spellings Python's json module writes and reads.
std::optional<double> json_number(std::string_view s) {
    s = trim(s);
    if (s == "NaN") return std::numeric_limits<double>::quiet_NaN();
    if (s == "Infinity") return std::numeric_limits<double>::infinity();
    if (s == "-Infinity") return -std::numeric_limits<double>::infinity();
    const char first = s.empty() ? '\0' : s.front();
    if (!(first == '-' || (first >= '0' && first <= '9'))) return std::nullopt;
    double value = 0.0;
    const auto res = std::from_chars(s.data(), s.data() + s.size(), value);
    if (res.ec != std::errc() || res.ptr != s.data() + s.size()) return std::nullopt;
    return value;
}

std::optional<long long> json_integer(std::string_view s) {
    s = trim(s);
    long long value = 0;
    const auto res = std::from_chars(s.data(), s.data() + s.size(), value);
    if (res.ec != std::errc() || res.ptr != s.data() + s.size()) return std::nullopt;
    return value;
}

std::optional<bool> json_bool(std::string_view s) {
    s = trim(s);
    if (s == "true") return true;
    if (s == "false") return false;
    return std::nullopt;
}

// A JSON string literal; \uXXXX escapes are decoded for the BMP only (enough for these keys).
std::optional<std::string> json_string(std::string_view s) {
    s = trim(s);
    if (s.size() < 2 || s.front() != '"' || s.back() != '"') return std::nullopt;
    std::string out;
    for (std::size_t i = 1; i + 1 < s.size(); ++i) {
        char c = s[i];
        if (c == '"') return std::nullopt;
        if (c != '\\') {
            out += c;
            continue;
        }
        if (++i >= s.size() - 1) return std::nullopt;  // a lone backslash before the quote
        switch (c = s[i]) {
            case '"':
            case '\\':
            case '/':
                out += c;
                break;
            case 'b':
                out += '\b';
                break;
            case 'f':
                out += '\f';
                break;
            case 'n':
                out += '\n';
                break;
            case 'r':
                out += '\r';
                break;
            case 't':
                out += '\t';
                break;
            case 'u': {
                unsigned code = 0;
                if (i + 4 >= s.size() - 1) return std::nullopt;
                const auto res = std::from_chars(s.data() + i + 1, s.data() + i + 5, code, 16);
                if (res.ec != std::errc() || res.ptr != s.data() + i + 5) return std::nullopt;
                i += 4;
                if (code < 0x80) {
                    out += static_cast<char>(code);
                } else if (code < 0x800) {
                    out += static_cast<char>(0xC0 | (code >> 6));
                    out += static_cast<char>(0x80 | (code & 0x3F));
                } else {
                    out += static_cast<char>(0xE0 | (code >> 12));
                    out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
                    out += static_cast<char>(0x80 | (code & 0x3F));
                }
                break;
            }
            default:
                return std::nullopt;
        }
    }
    return out;
}

// Keys added after schema 1: optional in a model of an older schema, then this JSON value.
struct LaterKey {
    std::string_view name;
    int since;
    std::string_view json_default;
};
constexpr LaterKey kLaterKeys[] = {
    {"agent_type", 2, "\"unknown\""},
    {"temperature", 2, "1.0"},
    {"license", 3, "\"unspecified\""},
};

class PropReader {
public:
    PropReader(const std::map<std::string, std::string>& props, const std::string& source)
        : props_(props), source_(source) {}

    // The schema the other keys are read by: gcf.schema_version when present (read first, so
    // that its own type and range errors come first), else this runtime's, so that a file
    // without gcf keys reports its first missing key in field order.
    void read_schema() {
        if (props_.count(kMetadataPrefix + std::string("schema_version")) == 0) return;
        schema_ = integer("schema_version");
        if (schema_ < kMinSchemaVersion || schema_ > kSchemaVersion) {
            throw Error("metadata schema " + std::to_string(schema_) +
                            " is outside the schemas this runtime reads (" +
                            std::to_string(kMinSchemaVersion) + " to " +
                            std::to_string(kSchemaVersion) + ")",
                        source_);
        }
    }

    double number(const char* name) const { return parsed(name, json_number, "a number"); }
    std::string text(const char* name) const { return parsed(name, json_string, "a string"); }
    bool flag(const char* name) const { return parsed(name, json_bool, "true or false"); }
    int integer(const char* name) const {
        const long long value = parsed(name, json_integer, "an integer");
        if (value < 0 || value > kMaxDimension) {
            throw Error(
                "metadata key " + key_repr(name) + " is out of range: " + std::to_string(value),
                source_);
        }
        return static_cast<int>(value);
    }
    std::string object(const char* name) const {
        const std::string_view value = trim(raw(name));
        if (value.size() < 2 || value.front() != '{' || value.back() != '}')
            fail(name, "a JSON object");
        return std::string(value);
    }

private:
    static std::string key_repr(const char* name) {
        return detail::py_repr(kMetadataPrefix + std::string(name));
    }

    std::string_view raw(const char* name) const {
        const auto it = props_.find(kMetadataPrefix + std::string(name));
        if (it == props_.end()) {
            for (const LaterKey& later : kLaterKeys) {
                if (later.since > schema_ && later.name == std::string_view(name))
                    return later.json_default;
            }
            throw Error(
                "metadata key " + key_repr(name) +
                    " is missing; this is not a gcf export (re-export it with `gcf export`)",
                source_);
        }
        return it->second;
    }

    template <typename T>
    T parsed(const char* name, std::optional<T> (*parse)(std::string_view),
             const char* expected) const {
        const auto value = parse(raw(name));
        if (!value) fail(name, expected);
        return *value;
    }

    [[noreturn]] void fail(const char* name, const char* expected) const {
        throw Error("metadata key " + key_repr(name) + " is not JSON " + expected + ": " +
                        detail::py_repr(raw(name)),
                    source_);
    }

    const std::map<std::string, std::string>& props_;
    const std::string& source_;
    int schema_ = kSchemaVersion;
};

}  // namespace

SceneSpec ModelMetadata::spec() const {
    SceneSpec spec{dt, t_obs, t_pred, n_max, radius, target_as_neighbor};
    spec.validate();
    return spec;
}

ModelMetadata ModelMetadata::from_props(const std::map<std::string, std::string>& props,
                                        const std::string& source) {
    PropReader read(props, source);
    read.read_schema();
    ModelMetadata m;
    // Field order of the Python dataclass, so that the first missing key reported is the same.
    m.dt = read.number("dt");
    m.t_obs = read.integer("t_obs");
    m.t_pred = read.integer("t_pred");
    m.k_modes = read.integer("k_modes");
    m.top_k = read.integer("top_k");
    m.n_max = read.integer("n_max");
    m.radius = read.number("radius");
    m.target_as_neighbor = read.flag("target_as_neighbor");
    m.variant = read.text("variant");
    m.data = read.text("data");
    m.agent_type = read.text("agent_type");
    m.license = read.text("license");
    m.package_version = read.text("package_version");
    m.checkpoint_sha256 = read.text("checkpoint_sha256");
    m.with_attention = read.flag("with_attention");
    m.precision = read.text("precision");
    m.temperature = read.number("temperature");
    m.val_metrics_json = read.object("val_metrics");
    m.convention = read.text("convention");
    m.convention_version = read.integer("convention_version");
    m.stationary_eps = read.number("stationary_eps");
    m.schema_version = read.integer("schema_version");  // range checked by read_schema()

    if (m.convention != kConvention || m.convention_version != kConventionVersion) {
        throw Error("normalization convention " + m.convention + " v" +
                        std::to_string(m.convention_version) + " is not the supported " +
                        kConvention + " v" + std::to_string(kConventionVersion),
                    source);
    }
    if (m.stationary_eps != kStationaryEps) {
        throw Error("stationary threshold " + detail::py_str(m.stationary_eps) +
                        " differs from this runtime's " + detail::py_str(kStationaryEps),
                    source);
    }
    if (std::find(std::begin(kVariants), std::end(kVariants), m.variant) == std::end(kVariants)) {
        throw Error("unknown variant " + detail::py_repr(m.variant), source);
    }
    if (!(std::isfinite(m.temperature) && m.temperature > 0)) {
        throw Error("temperature=" + detail::py_str(m.temperature) +
                        " must be a positive finite number",
                    source);
    }
    if (m.top_k < 1 || m.top_k > m.k_modes) {
        throw Error("top_k=" + std::to_string(m.top_k) +
                        " must be between 1 and k_modes=" + std::to_string(m.k_modes),
                    source);
    }
    try {
        m.spec();
    } catch (const Error& err) {
        throw Error(err.reason(), source);
    }
    return m;
}

}  // namespace gcf
