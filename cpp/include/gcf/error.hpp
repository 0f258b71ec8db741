// gcf::Error: the one exception the library throws for bad input or a bad model (mirrors
// gcf_rt/errors.py). what() is one line such as "tracks.csv:12: field 'x': not a number ('abc')".
#pragma once

#include <cstddef>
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

// An Error about one scene of a predict call: what() is "scene <i>: <problem>", so that a caller
// can name the agent behind scene i (as gcf_predict does).
class SceneError : public Error {
public:
    SceneError(std::size_t scene, const std::string& problem);
    std::size_t scene() const noexcept { return scene_; }
    const std::string& problem() const noexcept { return problem_; }

private:
    std::size_t scene_;
    std::string problem_;
};

}  // namespace gcf
