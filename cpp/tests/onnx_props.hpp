// Read and replace an ONNX file's metadata_props without protobuf or onnx: ModelProto keeps them
// as repeated field 14 of (key = 1, value = 2) strings, and every other top-level field can be
// copied byte for byte (the same trick as runtime/tests/conftest.py:copy_with_metadata).
#pragma once

#include <cstdint>
#include <fstream>
#include <iterator>
#include <map>
#include <stdexcept>
#include <string>

namespace gcf::test {

namespace detail {

inline std::uint64_t read_varint(const std::string& data, std::size_t& i) {
    std::uint64_t value = 0;
    for (int shift = 0; i < data.size() && shift < 64; shift += 7) {
        const auto byte = static_cast<unsigned char>(data[i++]);
        value |= std::uint64_t(byte & 0x7F) << shift;
        if (byte < 0x80) return value;
    }
    throw std::runtime_error("truncated protobuf varint");
}

inline std::string varint(std::uint64_t value) {
    std::string out;
    do {
        const auto low = static_cast<unsigned char>(value & 0x7F);
        value >>= 7;
        out += static_cast<char>(low | (value ? 0x80 : 0));
    } while (value);
    return out;
}

inline std::string length_delimited(int field, const std::string& payload) {
    return varint(std::uint64_t(field) << 3 | 2) + varint(payload.size()) + payload;
}

// Calls visit(field, wire_type, start, end) for each top-level field of a message.
template <typename Visit>
void for_each_field(const std::string& data, Visit visit) {
    for (std::size_t i = 0; i < data.size();) {
        const std::size_t start = i;
        const std::uint64_t key = read_varint(data, i);
        const int wire = static_cast<int>(key & 7);
        std::size_t body = i;
        if (wire == 0) {
            read_varint(data, i);
        } else if (wire == 2) {
            const std::uint64_t length = read_varint(data, i);
            body = i;
            i += length;
        } else if (wire == 1 || wire == 5) {
            i += wire == 1 ? 8 : 4;
        } else {
            throw std::runtime_error("unsupported protobuf wire type");
        }
        if (i > data.size()) throw std::runtime_error("truncated protobuf field");
        visit(static_cast<int>(key >> 3), wire, start, body, i);
    }
}

}  // namespace detail

inline std::string read_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

inline std::map<std::string, std::string> read_props(const std::string& model_path) {
    const std::string data = read_bytes(model_path);
    std::map<std::string, std::string> props;
    detail::for_each_field(data, [&](int field, int, std::size_t, std::size_t body,
                                     std::size_t end) {
        if (field != 14) return;
        const std::string entry = data.substr(body, end - body);
        std::string key, value;
        detail::for_each_field(entry, [&](int f, int, std::size_t, std::size_t b, std::size_t e) {
            (f == 1 ? key : value) = entry.substr(b, e - b);
        });
        props[key] = value;
    });
    return props;
}

// Copies `src` to `dst` with its metadata_props replaced by `props`.
inline void copy_with_props(const std::string& src, const std::string& dst,
                            const std::map<std::string, std::string>& props) {
    const std::string data = read_bytes(src);
    std::string out;
    detail::for_each_field(data,
                           [&](int field, int, std::size_t start, std::size_t, std::size_t end) {
                               if (field != 14) out += data.substr(start, end - start);
                           });
    for (const auto& [key, value] : props) {
        out += detail::length_delimited(
            14, detail::length_delimited(1, key) + detail::length_delimited(2, value));
    }
    std::ofstream(dst, std::ios::binary) << out;
}

}  // namespace gcf::test
