// gcf_predict: the C++ twin of `gcf-rt predict` (gcf_rt/cli.py, Predictor.predict_tracks): same
// options, same CSV, same one-line errors with exit code 2.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "cli_options.hpp"
#include "gcf/contract.hpp"
#include "gcf/error.hpp"
#include "gcf/predictor.hpp"
#include "gcf/track_csv.hpp"
#include "prediction_writer.hpp"
#include "python_format.hpp"

namespace {

using namespace gcf;
using detail::py_g;
using detail::py_repr;

constexpr int kExitBadInput = 2;
constexpr std::size_t kListedSkips = 8;  // skipped ids named in the summary before "..."
// Scenes per block of steps: the Python Predictor's DEFAULT_MAX_BATCH, which is also the
// default Options::max_batch that chunks each predict call.
constexpr std::size_t kBlockScenes = 256;

struct TrackPrediction {
    std::vector<std::int64_t> agent;  // per scene: agent code
    std::vector<std::int64_t> step;   // per scene: last observed grid step
    std::vector<Prediction> predictions;
    std::vector<std::int64_t> skipped;  // agent codes with too little history
};

// _grid_step: the grid step of time `at` (seconds); a time between grid points is refused.
std::int64_t grid_step_of(double at, double dt) {
    const StepRange steps = std::isfinite(at) ? grid_steps(at, at, dt) : StepRange{};
    if (steps.size() != 1) {
        throw Error("prediction time " + py_g(at) + " s is not on the model grid (multiples of " +
                        py_g(dt) + " s)",
                    std::nullopt, std::nullopt, "at");
    }
    return steps.first;
}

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

// Scenes of consecutive steps, predicted in one call.
class Block {
public:
    bool empty() const { return steps_.empty(); }
    void add(StepScenes at) { steps_.push_back(std::move(at)); }

    // Predicts every scene of the block into `result`, then empties the block.
    void predict(const Predictor& predictor, const GridTracks& grid, int top_k,
                 TrackPrediction& result) {
        const SceneSpec& spec = predictor.spec();
        const std::size_t t_obs = static_cast<std::size_t>(spec.t_obs);
        const std::size_t first = result.predictions.size();
        std::vector<Scene> scenes;
        for (const StepScenes& at : steps_) {
            const std::size_t n = at.segments.size();
            for (std::size_t i = 0; i < n; ++i) {
                scenes.push_back({at.windows.data() + i * t_obs, t_obs, at.windows.data(), n,
                                  static_cast<std::ptrdiff_t>(i)});
                result.agent.push_back(grid.agent[at.segments[i]]);
                result.step.push_back(at.step);
            }
        }
        result.predictions.resize(first + scenes.size());
        try {
            predictor.predict(scenes.data(), scenes.size(), result.predictions.data() + first,
                              top_k);
        } catch (const SceneError& err) {  // name the agent, as _require_finite does
            const std::size_t row = first + err.scene();
            throw Error(err.problem() + " for agent " +
                        py_repr(grid.agent_names[result.agent[row]]) + " at t0 " +
                        py_g(static_cast<double>(result.step[row]) * spec.dt) +
                        " s; its track is probably corrupt");
        }
        steps_.clear();
    }

private:
    std::vector<StepScenes> steps_;
};

// Predictor.predict_tracks: resample, then every scene at every step (or at `at_s` seconds).
// Steps are grouped into blocks as _step_blocks does (a block starts where the running scene
// count passes a multiple of kBlockScenes), so that onnxruntime sees the batches it sees in
// Python and both print the same digits.
TrackPrediction predict_tracks(const Predictor& predictor, const TrackTable& table,
                               std::optional<double> at_s, std::optional<int> top_k,
                               std::optional<double> dt_in) {
    const SceneSpec& spec = predictor.spec();
    const GridTracks grid = resample(table, spec.dt, dt_in);
    std::optional<std::int64_t> only;
    if (at_s) only = grid_step_of(*at_s, spec.dt);
    const std::vector<std::int64_t> steps =
        only ? std::vector<std::int64_t>{*only} : scene_steps(grid, spec);
    TrackPrediction result;
    if (top_k && *top_k < 1) {  // Predictor takes 0 for "the model's"; the CLI refuses it
        throw Error("top_k must be between 1 and the model's " + std::to_string(predictor.modes()) +
                    ", got " + std::to_string(*top_k));
    }
    const int k = top_k.value_or(0);
    predictor.predict(nullptr, 0, nullptr, k);  // checks top_k even when nothing is predicted
    Block block;
    std::size_t scenes_before = 0, block_id = 0;
    for (const std::int64_t step : steps) {
        StepScenes at = scenes_at(grid, spec, step);
        if (at.segments.empty()) continue;
        if (!block.empty() && scenes_before / kBlockScenes != block_id) {
            block.predict(predictor, grid, k, result);
        }
        block_id = scenes_before / kBlockScenes;
        scenes_before += at.segments.size();
        block.add(std::move(at));
    }
    if (!block.empty()) block.predict(predictor, grid, k, result);
    result.skipped = short_history_agents(grid, spec.t_obs, only);
    return result;
}

// One line for stderr: what was read, predicted, skipped and dropped (cli._summary).
std::string summary(const TrackTable& table, const TrackPrediction& result, const SceneSpec& spec,
                    double time_unit, const std::string& time_col, std::optional<double> dt_in) {
    const auto interval = dt_in ? dt_in : table.median_interval();
    const std::string sampled = interval ? ", sampled every " + py_g(*interval) + " s" : "";
    const std::set<std::int64_t> agents(result.agent.begin(), result.agent.end());
    const std::set<std::int64_t> times(result.step.begin(), result.step.end());
    std::string line = "gcf_predict: read " + std::to_string(table.size()) + " rows of " +
                       std::to_string(table.agent_names.size()) + " agents (time column " +
                       py_repr(time_col) + " in units of " + py_g(time_unit) + " s" + sampled +
                       "); predicted " + std::to_string(result.predictions.size()) + " scenes of " +
                       std::to_string(agents.size()) + " agents at " +
                       std::to_string(times.size()) + " times; skipped " +
                       std::to_string(result.skipped.size()) + " agents with under " +
                       std::to_string(spec.t_obs) + " steps of " + py_g(spec.dt) + " s history";
    if (!result.skipped.empty()) {
        std::string shown;
        for (std::size_t i = 0; i < std::min(kListedSkips, result.skipped.size()); ++i) {
            shown += (i ? ", " : "") + table.agent_names[result.skipped[i]];
        }
        line += " (" + shown + (result.skipped.size() > kListedSkips ? ", ..." : "") + ")";
    }
    if (table.dropped_duplicates) {
        line += "; dropped " + std::to_string(table.dropped_duplicates) + " exact duplicate rows";
    }
    return line;
}

int run(const cli::CliOptions& opts) {
    if (opts.out) cli::check_output_path(*opts.out);
    const Predictor predictor(opts.model);
    const TrackTable table = read_tracks_csv(opts.tracks, opts.columns, opts.time_unit);
    TrackPrediction result;
    try {
        const std::optional<double> at_s =
            opts.at ? std::optional<double>(*opts.at * opts.time_unit) : std::nullopt;
        result = predict_tracks(predictor, table, at_s, opts.top_k, opts.dt_in);
    } catch (const Error& err) {
        if (err.path() != table.source && err.field() != "at") throw;
        // Coarse sampling and an off-grid --at depend on how the time column was read.
        throw Error(err.reason() + "; time column " + py_repr(opts.columns.time) + " read as " +
                        py_g(opts.time_unit) + " s per unit (--time-unit)",
                    err.path(), err.line(), err.field());
    }
    // Output order: t0, then agent code, then mode, then step (scenes come in step order).
    std::vector<std::size_t> order(result.predictions.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        return result.step[a] != result.step[b] ? result.step[a] < result.step[b]
                                                : result.agent[a] < result.agent[b];
    });
    std::vector<cli::SceneOutput> scenes;
    for (const std::size_t i : order) {
        scenes.push_back(
            {&table.agent_names[result.agent[i]], result.step[i], &result.predictions[i]});
    }
    cli::write_prediction(scenes, predictor.spec().dt, opts.time_unit, opts.out);
    std::cerr << summary(table, result, predictor.spec(), opts.time_unit, opts.columns.time,
                         opts.dt_in)
              << "\n";
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    try {
        const cli::CliOptions opts = cli::parse_cli(argc, argv);
        if (opts.help) {
            std::cout << cli::usage();
            return 0;
        }
        return run(opts);
    } catch (const cli::UsageError& err) {
        std::cerr << "gcf_predict: error: " << err.what() << " (see gcf_predict --help)\n";
        return kExitBadInput;
    } catch (const Error& err) {
        std::cerr << "gcf_predict: error: " << err.what() << "\n";
        return kExitBadInput;
    } catch (const std::exception& err) {
        std::cerr << "gcf_predict: internal error: " << err.what() << "\n";
        return 1;
    }
}
