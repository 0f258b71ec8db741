#include "gcf/track_prediction.hpp"

#include <algorithm>
#include <memory>
#include <set>
#include <string>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf {
namespace {

using detail::py_g;
using detail::py_repr;

// _short_history_agents: never T_obs consecutive grid steps, or (at `step`) present then with
// fewer than T_obs steps behind them. Sorted agent codes.
std::vector<std::int64_t> short_history_agents(const GridTracks& grid, int t_obs,
                                               std::optional<std::int64_t> step) {
    std::set<std::int64_t> codes;
    if (!step) {
        std::set<std::int64_t> long_enough;
        for (std::size_t s = 0; s < grid.segments(); ++s) {
            if (grid.length[s] >= t_obs) long_enough.insert(grid.agent[s]);
        }
        for (std::int64_t a = 0; a < static_cast<std::int64_t>(grid.agent_names.size()); ++a) {
            if (!long_enough.count(a)) codes.insert(a);
        }
    } else {
        for (std::size_t s = 0; s < grid.segments(); ++s) {
            const bool present = grid.start[s] <= *step && grid.end(s) >= *step;
            if (present && grid.start[s] > *step - t_obs + 1) codes.insert(grid.agent[s]);
        }
    }
    return {codes.begin(), codes.end()};
}

// The float64 neighbour histories of one block stay within this (Predictor.BLOCK_BYTES): a model
// of a large n_max predicts a crowd a slice of agents at a time.
constexpr std::size_t kBlockBytes = std::size_t{64} << 20;

// Scenes per block (Predictor.block_scenes): max_batch, fewer where the model's n_max would
// make a block's neighbour histories outgrow kBlockBytes.
std::size_t block_scenes(const Predictor& predictor) {
    const SceneSpec& spec = predictor.spec();
    const std::size_t per_scene = static_cast<std::size_t>(spec.n_max) *
                                  static_cast<std::size_t>(spec.t_obs) * 2 * sizeof(double);
    const auto max_batch = static_cast<std::size_t>(predictor.options().max_batch);
    return std::max<std::size_t>(1, std::min(max_batch, kBlockBytes / per_scene));
}

// Scenes predicted in one call (grid.SceneBlock): every target of consecutive steps, or a
// slice of the targets of one crowded step, each with all of its step's candidates.
class Block {
public:
    bool empty() const { return parts_.empty(); }
    void add(std::shared_ptr<const StepScenes> at, std::size_t first, std::size_t last) {
        parts_.push_back({std::move(at), first, last});
    }

    // Predicts every scene of the block into `out` (step, then agent code), then empties the
    // block.
    void predict(const Predictor& predictor, const GridTracks& grid, int top_k, TrackBlock& out) {
        const SceneSpec& spec = predictor.spec();
        const std::size_t t_obs = static_cast<std::size_t>(spec.t_obs);
        std::vector<Scene> scenes;
        out.agent.clear();
        out.step.clear();
        out.time_origin = grid.time_origin;
        for (const Part& part : parts_) {
            const StepScenes& at = *part.scenes;
            const std::size_t n = at.segments.size();
            for (std::size_t i = part.first; i < part.last; ++i) {
                scenes.push_back({at.windows.data() + i * t_obs, t_obs, at.windows.data(), n,
                                  static_cast<std::ptrdiff_t>(i)});
                out.agent.push_back(grid.agent[at.segments[i]]);
                out.step.push_back(at.step);
            }
        }
        out.predictions.resize(scenes.size());
        try {
            predictor.predict(scenes.data(), scenes.size(), out.predictions.data(), top_k);
        } catch (const SceneError& err) {  // name the agent, as _require_finite does
            const std::size_t row = err.scene();
            throw Error(err.problem() + " for agent " +
                        py_repr(grid.agent_names[out.agent[row]]) + " at t0 " +
                        py_g(grid.time(out.step[row])) + " s; its track is probably corrupt");
        }
        parts_.clear();
    }

private:
    struct Part {
        std::shared_ptr<const StepScenes> scenes;
        std::size_t first, last;  // targets [first, last) of the step
    };
    std::vector<Part> parts_;
};

}  // namespace

std::vector<std::int64_t> predict_tracks(const Predictor& predictor, const TrackTable& table,
                                         std::optional<double> at_s, std::optional<int> top_k,
                                         std::optional<double> dt_in,
                                         const std::function<void(const TrackBlock&)>& on_block) {
    const SceneSpec& spec = predictor.spec();
    const double origin = at_s ? prediction_time(*at_s) : 0.0;
    const GridTracks grid = resample(table, spec.dt, dt_in, origin);
    std::optional<std::int64_t> only;
    if (at_s) only = 0;  // the instant itself: step 0 of the grid anchored there
    if (top_k && *top_k < 1) {  // Predictor takes 0 for "the model's"; here that is nullopt
        throw Error("top_k must be between 1 and the model's " + std::to_string(predictor.modes()) +
                    ", got " + std::to_string(*top_k));
    }
    const int k = top_k.value_or(0);
    predictor.predict(nullptr, 0, nullptr, k);  // checks top_k even when nothing is predicted
    const std::vector<std::int64_t> steps =
        only ? std::vector<std::int64_t>{*only} : scene_steps(grid, spec);
    const std::size_t limit = block_scenes(predictor);
    Block block;
    TrackBlock out;
    const auto flush = [&] {
        if (block.empty()) return;
        block.predict(predictor, grid, k, out);
        on_block(out);
    };
    // grid.step_blocks: steps grouped by their running scene count; a step of more than
    // `limit` scenes ends the group and is split by agent, and the count starts again after it.
    std::size_t scenes_before = 0, block_id = 0;
    for (const std::int64_t step : steps) {
        auto at = std::make_shared<const StepScenes>(scenes_at(grid, spec, step));
        const std::size_t n = at->segments.size();
        if (n == 0) continue;
        if (n > limit) {
            flush();
            for (std::size_t first = 0; first < n; first += limit) {
                block.add(at, first, std::min(n, first + limit));
                flush();
            }
            scenes_before = block_id = 0;
            continue;
        }
        if (!block.empty() && scenes_before / limit != block_id) flush();
        block_id = scenes_before / limit;
        scenes_before += n;
        block.add(std::move(at), 0, n);
    }
    flush();
    return short_history_agents(grid, spec.t_obs, only);
}

}  // namespace gcf
