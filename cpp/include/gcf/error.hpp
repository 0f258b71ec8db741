// gcf::Error: the one exception the library throws for bad input or a bad model (mirrors
// gcf_rt/errors.py). what() is one line such as "tracks.csv:12: field 'x': not a number ('abc')".
#pragma once

#include <optional>
#include <stdexcept>
#include <string>

namespace gcf {

class Error : public std::runtime_error {
public:
    explicit Error(const std::string& reason, std::optional<std::string> path = std::nullopt,
                   std::optional<long long> line = std::nullopt,
                   std::optional<std::string> field = std::nullopt);

    const std::string& reason() const noexcept { return reason_; }
    const std::optional<std::string>& path() const noexcept { return path_; }
    const std::optional<long long>& line() const noexcept { return line_; }
    const std::optional<std::string>& field() const noexcept { return field_; }

private:
    std::string reason_;
    std::optional<std::string> path_;
    std::optional<long long> line_;
    std::optional<std::string> field_;
};

}  // namespace gcf
