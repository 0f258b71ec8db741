// Prediction files as gcf_rt/output.py writes them: CSV (one row per predicted point) or JSON (one
// object per scene), times in the input's own units: t0 = step * dt / time_unit and
// t = t0 + s * dt / time_unit for predicted step s = 1..T_pred.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "gcf/predictor.hpp"

namespace gcf::cli {

// One scene to write; the caller orders them by step, then agent code.
struct SceneOutput {
    const std::string* agent_id;
    std::int64_t step;
    const Prediction* prediction;
};

// Refuses an output name whose extension picks no format, before any work is done.
void check_output_path(const std::string& path);

// Writes CSV or JSON by the extension of `path`, or CSV to stdout when there is no path.
void write_prediction(const std::vector<SceneOutput>& scenes, double dt, double time_unit,
                      const std::optional<std::string>& path);

}  // namespace gcf::cli
