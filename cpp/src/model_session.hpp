// A loaded ONNX session plus what was read from it once at load: metadata, checked I/O layout.
#pragma once

#include <string>

#include "gcf/metadata.hpp"
#include "gcf/predictor.hpp"
#include "ort_api.hpp"

namespace gcf::detail {

struct ModelSession {
    ModelSession(const std::string& model_path, const Options& options);

    std::string path;
    Ort::Env env;
    Ort::Session session{nullptr};
    Ort::MemoryInfo cpu_memory{nullptr};
    ModelMetadata metadata;
    SceneSpec spec;
    int output_modes = 0;  // modes the model returns (>= metadata.top_k)
    int batch_limit = 0;   // scenes per Run: Options::max_batch, or 1 for a fixed-batch export
    bool shrink_arena = false;  // Options::arena == Arena::shrink: every Run says so
};

// Contract names: the model's I/O as gcf_export writes them.
inline constexpr const char* kTargetObs = "target_obs";
inline constexpr const char* kNeighborObs = "neighbor_obs";
inline constexpr const char* kNeighborMask = "neighbor_mask";
inline constexpr const char* kTrajectories = "trajectories";
inline constexpr const char* kProbabilities = "probabilities";
inline constexpr const char* kModeIndices = "mode_indices";

}  // namespace gcf::detail
