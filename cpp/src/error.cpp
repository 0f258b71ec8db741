#include "gcf/error.hpp"

#include "python_format.hpp"

namespace gcf {
namespace {

std::string format_message(const std::string& reason, const std::optional<std::string>& path,
                           const std::optional<long long>& line,
                           const std::optional<std::string>& field) {
    std::string where;
    if (path) {
        where = *path + (line ? ":" + std::to_string(*line) : std::string()) + ": ";
    }
    const std::string what = field ? "field '" + *field + "': " : std::string();
    return detail::one_line(where + what + reason);
}

}  // namespace

Error::Error(const std::string& reason, std::optional<std::string> path,
             std::optional<long long> line, std::optional<std::string> field)
    : std::runtime_error(format_message(reason, path, line, field)),
      reason_(reason),
      path_(std::move(path)),
      line_(line),
      field_(std::move(field)) {}

SceneError::SceneError(std::size_t scene, const std::string& problem)
    : Error("scene " + std::to_string(scene) + ": " + problem), scene_(scene), problem_(problem) {}

}  // namespace gcf
