#include "gcf/predictor.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "gcf/error.hpp"
#include "gcf/version.hpp"
#include "model_session.hpp"
#include "python_format.hpp"
#include "sha256.hpp"
#include "workspace.hpp"

namespace gcf {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

void check_history(const Point* points, std::size_t n, std::size_t scene, const std::string& what) {
    for (std::size_t i = 0; i < n; ++i) {
        if (!std::isfinite(points[i].x) || !std::isfinite(points[i].y)) {
            throw SceneError(scene, what + " point " + std::to_string(i) + " is not finite (" +
                                        detail::py_str(points[i].x) + ", " +
                                        detail::py_str(points[i].y) + ")");
        }
    }
}

void validate(const Scene& scene, std::size_t index, const SceneSpec& spec) {
    if (scene.steps != static_cast<std::size_t>(spec.t_obs)) {
        throw SceneError(index, "history has " + std::to_string(scene.steps) +
                                    " points; the model needs t_obs=" + std::to_string(spec.t_obs));
    }
    if (scene.target == nullptr) throw SceneError(index, "no target history");
    if (scene.neighbor_count > 0 && scene.neighbors == nullptr) {
        throw SceneError(index, "neighbor_count is " + std::to_string(scene.neighbor_count) +
                                    " but neighbors is null");
    }
    if (scene.self_index < -1 ||
        scene.self_index >= static_cast<std::ptrdiff_t>(scene.neighbor_count)) {
        throw SceneError(index, "self_index " + std::to_string(scene.self_index) +
                                    " is not -1 or a row of " +
                                    std::to_string(scene.neighbor_count) + " neighbours");
    }
    check_history(scene.target, scene.steps, index, "target");
    for (std::size_t c = 0; c < scene.neighbor_count; ++c) {
        check_history(scene.neighbors + c * scene.steps, scene.steps, index,
                      "neighbour " + std::to_string(c));
    }
}

bool all_finite(const float* values, std::size_t n) {
    return std::all_of(values, values + n, [](float v) { return std::isfinite(v); });
}

// A top-k of a softmax sums to at most 1; float32 rounding stays far below this slack
// (predictor.DISTRIBUTION_SLACK).
constexpr double kDistributionSlack = 1e-3;

// Each in [0, 1], summing to at most 1, the first above 0 (renormalising divides by the sum).
// A plain sum: no allocation, and against a slack of 1e-3 its rounding cannot matter.
bool is_distribution(const float* p, std::size_t n) {
    double total = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
        if (!(p[i] >= 0 && p[i] <= 1)) return false;
        total += p[i];
    }
    return total <= 1 + kDistributionSlack && p[0] > 0;
}

}  // namespace

struct Predictor::Impl {
    Impl(const std::string& path, const Options& options)
        : options(options), model(path, options), pool(model) {}

    // One Run over scenes [first, first + count) of a validated range; count <= batch_limit.
    void run_chunk(const Scene* scenes, std::size_t first, std::size_t count, Prediction* out,
                   int top_k, CallTimings& timings);

    Options options;
    detail::ModelSession model;
    detail::WorkspacePool pool;
};

void Predictor::Impl::run_chunk(const Scene* all_scenes, std::size_t first, std::size_t count,
                                Prediction* all_out, int top_k, CallTimings& timings) {
    const SceneSpec& spec = model.spec;
    const Scene* scenes = all_scenes + first;
    Prediction* out = all_out + first;
    auto lease = pool.acquire();
    detail::Workspace& ws = *lease;
    ws.reserve(count);

    auto start = Clock::now();
    for (std::size_t b = 0; b < count; ++b) {
        const Scene& s = scenes[b];
        ws.frames[b] = TargetFrame::fit(s.target, spec.t_obs);
        ws.dropped[b] = select_neighbors(s.target, s.neighbors, s.neighbor_count, s.self_index,
                                         spec, ws.selection, ws.chosen[b]);
        try {
            assemble(s.target, s.neighbors, ws.chosen[b], ws.frames[b], spec, ws.target(b),
                     ws.neighbors(b), ws.mask(b));
        } catch (const Error& err) {
            throw SceneError(first + b, err.reason());
        }
    }
    Ort::IoBinding& binding = ws.binding(count);
    timings.prepare_s += seconds_since(start);

    start = Clock::now();
    model.session.Run(ws.run_options, binding);
    timings.run_s += seconds_since(start);

    start = Clock::now();
    const int k = top_k, t_pred = spec.t_pred, all_k = model.output_modes;
    for (std::size_t b = 0; b < count; ++b) {
        const float* traj = ws.trajectories(b);
        const float* prob = ws.probabilities(b);
        // Every mode is checked, as the Python runtime checks the whole output.
        if (!all_finite(traj, std::size_t(all_k) * t_pred * 2)) {
            throw SceneError(first + b, "model trajectories are not finite");
        }
        if (!all_finite(prob, std::size_t(all_k))) {
            throw SceneError(first + b, "model probabilities are not finite");
        }
        if (!is_distribution(prob, std::size_t(all_k))) {
            throw SceneError(first + b,
                             "model probabilities are not a distribution (each in [0, 1], "
                             "summing to at most 1, the first above 0)");
        }
        Prediction& p = out[b];
        p.modes = k;
        p.steps = t_pred;
        // The first k modes (the model ranks them), renormalised in double like the Python side.
        p.probabilities.assign(prob, prob + k);
        const double total = numpy_sum(p.probabilities.data(), p.probabilities.size());
        for (double& v : p.probabilities) v /= total;
        p.trajectories.resize(std::size_t(k) * t_pred);
        for (std::size_t i = 0; i < p.trajectories.size(); ++i) {
            const Point q{static_cast<double>(traj[2 * i]), static_cast<double>(traj[2 * i + 1])};
            p.trajectories[i] = ws.frames[b].inverse(q);
        }
        p.mode_indices.assign(ws.mode_indices(b), ws.mode_indices(b) + k);
        p.headings.resize(p.trajectories.size());
        path_headings(scenes[b].target, spec.t_obs, p.trajectories.data(), k, t_pred,
                      p.headings.data());
        p.neighbors.assign(ws.chosen[b].begin(), ws.chosen[b].end());
        p.neighbors_dropped = ws.dropped[b];
        p.source = Source::model;
    }
    timings.finish_s += seconds_since(start);
}

const char* source_name(Source source) {
    return source == Source::model ? "model" : "constant-velocity";
}

Arena parse_arena(const std::string& name) {
    if (name == "on") return Arena::on;
    if (name == "off") return Arena::off;
    if (name == "shrink") return Arena::shrink;
    throw Error("arena must be one of on, off, shrink, got '" + name + "'");
}

Predictor::Predictor(const std::string& model_path, Options options) {
    try {
        impl_ = std::make_unique<Impl>(model_path, options);
    } catch (const Ort::Exception& err) {
        throw Error("onnxruntime: " + detail::first_line(err.what()), model_path);
    }
}

Predictor::~Predictor() = default;

const ModelMetadata& Predictor::metadata() const {
    return impl_->model.metadata;
}
const SceneSpec& Predictor::spec() const {
    return impl_->model.spec;
}
int Predictor::modes() const {
    return impl_->model.metadata.top_k;
}
const Options& Predictor::options() const {
    return impl_->options;
}
Provenance Predictor::provenance() const {
    const detail::ModelSession& model = impl_->model;
    return {model.path, detail::sha256_file(model.path), model.metadata.checkpoint_sha256,
            version()};
}

Prediction Predictor::predict(const Scene& scene, int top_k) const {
    Prediction out;
    predict(&scene, 1, &out, top_k);
    return out;
}

void Predictor::predict(const Scene& scene, Prediction& out, int top_k) const {
    predict(&scene, 1, &out, top_k);
}

void Predictor::predict(const Scene* scenes, std::size_t count, Prediction* out, int top_k,
                        CallTimings* timings) const {
    const int model_k = impl_->model.metadata.top_k;
    if (top_k < 0 || top_k > model_k) {
        throw Error("top_k must be between 1 and the model's " + std::to_string(model_k) +
                    ", got " + std::to_string(top_k));
    }
    const int k = top_k == 0 ? model_k : top_k;
    if (count == 0) return;
    if (scenes == nullptr || out == nullptr) throw Error("predict: null scenes or outputs");
    CallTimings local;
    const auto start = Clock::now();
    for (std::size_t i = 0; i < count; ++i) validate(scenes[i], i, impl_->model.spec);
    local.prepare_s += seconds_since(start);
    const std::size_t chunk = static_cast<std::size_t>(impl_->model.batch_limit);
    try {
        for (std::size_t first = 0; first < count; first += chunk) {
            impl_->run_chunk(scenes, first, std::min(chunk, count - first), out, k, local);
        }
    } catch (const Ort::Exception& err) {
        throw Error("onnxruntime: " + detail::first_line(err.what()), impl_->model.path);
    }
    if (timings) *timings = local;
}

}  // namespace gcf
