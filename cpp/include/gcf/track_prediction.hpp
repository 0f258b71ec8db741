// The track pipeline of gcf_rt's Predictor.predict_tracks, for embedders: a TrackTable in,
// predictions of every agent with enough history out, block by block, so that memory is bounded
// by a block of Options::max_batch scenes and not by the recording.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "gcf/contract.hpp"
#include "gcf/predictor.hpp"

namespace gcf {

// Scenes of consecutive grid steps, ordered by step, then agent code.
struct TrackBlock {
    std::vector<std::int64_t> agent;  // per scene: code into TrackTable::agent_names
    std::vector<std::int64_t> step;   // per scene: grid step of the last observation
    std::vector<Prediction> predictions;
};

// The grid step of time `at_s` (seconds); a time between grid points (or beyond kMaxTimeS) is
// refused with field "at".
std::int64_t grid_step(double at_s, double dt);

// Resamples `table` (refusing a bad dt_in or coarse input), then predicts every scene at every
// grid step, or only at `at_s` seconds, handing each block to `on_block` before the next is
// built. Blocks are those of gcf_rt (a block starts where the running scene count passes a
// multiple of predictor.options().max_batch), so both runtimes feed onnxruntime the same
// batches. top_k: 1..predictor.modes(), nullopt for the model's. Returns the agent codes skipped
// for too little history, sorted. Throws gcf::Error, naming the agent of a bad scene.
std::vector<std::int64_t> predict_tracks(const Predictor& predictor, const TrackTable& table,
                                         std::optional<double> at_s, std::optional<int> top_k,
                                         std::optional<double> dt_in,
                                         const std::function<void(const TrackBlock&)>& on_block);

}  // namespace gcf
