#include "gcf/online.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf {
namespace {

constexpr std::int64_t kNoStep = std::numeric_limits<std::int64_t>::min();
// Ring slots beyond t_obs: a live agent's newest point is at most 3 steps past the newest
// complete step (its silence is under the gap limit), so a needed point is never overwritten.
constexpr std::size_t kRingSlack = 4;

}  // namespace

std::size_t OnlinePredictor::Track::slot(std::int64_t step) const {
    const auto size = static_cast<std::int64_t>(points.size());
    return static_cast<std::size_t>(((step % size) + size) % size);
}

void OnlinePredictor::Track::add(std::int64_t step, Point p) {
    points[slot(step)] = p;
    steps[slot(step)] = step;
    last_step = step;
}

bool OnlinePredictor::Track::has(std::int64_t step) const {
    return steps[slot(step)] == step;
}

OnlinePredictor::OnlinePredictor(const Predictor& predictor, OnlineOptions options)
    : predictor_(predictor), spec_(predictor.spec()), options_(options) {
    if (!is_gap(options_.forget_after, spec_.dt)) {
        throw Error("forget_after_s=" + detail::py_g(options_.forget_after) +
                    " must exceed the gap limit of the " + detail::py_g(spec_.dt) +
                    " s model step");
    }
    predictor_.predict(nullptr, 0, nullptr, options_.top_k);  // a bad top_k: refused now
}

const StepPredictions& OnlinePredictor::update(double t, const std::vector<std::string>& ids,
                                               const std::vector<Point>& xy) {
    if (ids.size() != xy.size()) {
        throw Error("time, agent and xy have different lengths (" + std::to_string(ids.size()) +
                    ", " + std::to_string(ids.size()) + ", " + std::to_string(xy.size()) + ")");
    }
    return update(t, ids.data(), xy.data(), ids.size());
}

// _validated_frame: the batch loader's checks (finite, one position per agent) on one frame.
void OnlinePredictor::check_frame(double t, const std::string* ids, const Point* xy,
                                  std::size_t count) {
    if (!std::isfinite(t) || t <= t_now_) {
        throw Error("frame time " + detail::py_str(t) +
                    " must be finite and later than the previous frame (" + detail::py_g(t_now_) +
                    " s)");
    }
    grid_steps(t, t, spec_.dt);  // throws for a time the grid cannot index (a C++-only check)
    if (count > 0 && (ids == nullptr || xy == nullptr))
        throw Error("update: null ids or positions");
    const std::string source = "frame t=" + detail::py_g(t);
    const auto line = [](std::size_t i) { return static_cast<long long>(i + 1); };
    for (const char* field : {"x", "y"}) {
        for (std::size_t i = 0; i < count; ++i) {
            const double v = field[0] == 'x' ? xy[i].x : xy[i].y;
            if (!std::isfinite(v)) {
                throw Error("not a finite number (" + detail::py_str(v) + ")", source, line(i),
                            field);
            }
        }
    }
    // Rows by (id, row), as np.lexsort orders them; repeats must agree.
    order_.resize(count);
    for (std::size_t i = 0; i < count; ++i) order_[i] = i;
    std::sort(order_.begin(), order_.end(), [&](std::size_t a, std::size_t b) {
        return ids[a] != ids[b] ? ids[a] < ids[b] : a < b;
    });
    for (std::size_t i = 1; i < count; ++i) {
        const std::size_t a = order_[i - 1], b = order_[i];
        if (ids[a] == ids[b] && (xy[a].x != xy[b].x || xy[a].y != xy[b].y)) {
            throw Error("agent " + detail::py_repr(ids[a]) +
                            " has two different positions at time " + detail::py_g(t) +
                            " (also line " + std::to_string(line(a)) + ")",
                        source, line(b), "time");
        }
    }
    t_now_ = t;  // only a valid frame moves time on
}

const StepPredictions& OnlinePredictor::update(double t, const std::string* ids, const Point* xy,
                                               std::size_t count) {
    check_frame(t, ids, xy, count);
    for (std::size_t i = 0; i < count; ++i) {
        const std::size_t row = order_[i];
        if (i > 0 && ids[order_[i - 1]] == ids[row]) continue;  // an exact repeat
        add_sample(ids[row], t, xy[row]);
    }
    for (auto& [name, track] : agents_) {
        if (!track.ended && is_gap(t - track.t, spec_.dt)) end_run(track);
    }
    const std::int64_t step = newest_complete_step(t);
    recycle_results();
    if (!last_emitted_ || step > *last_emitted_) {
        last_emitted_ = step;
        predict_at(step);
    }
    prune(step, t);
    return results_;
}

void OnlinePredictor::add_sample(const std::string& name, double t, Point xy) {
    const double dt = spec_.dt;
    auto it = agents_.find(name);
    if (it == agents_.end()) {
        Track track;
        track.points.resize(static_cast<std::size_t>(spec_.t_obs) + kRingSlack);
        track.steps.assign(track.points.size(), kNoStep);
        it = agents_.emplace(name, std::move(track)).first;
        start_run(it->second, t, xy);
        return;
    }
    Track& track = it->second;
    if (track.ended || is_gap(t - track.t, dt)) {
        if (!track.ended) end_run(track);
        start_run(track, t, xy);
        return;
    }
    const double times[2] = {track.t, t};
    const Point points[2] = {track.xy, xy};
    const std::int64_t last = grid_steps(t, t, dt).last;
    for (std::int64_t n = track.last_step + 1; n <= last; ++n) {
        const double grid_t = static_cast<double>(n) * dt;
        if (grid_t > t) break;  // a later sample may still interpolate it
        track.add(n, interpolate_at(times, points, 2, grid_t));
    }
    track.t = t;
    track.xy = xy;
}

void OnlinePredictor::start_run(Track& track, double t, Point xy) {
    const StepRange steps = grid_steps(t, t, spec_.dt);  // grid points within rounding slack of t
    track.t = t;
    track.xy = xy;
    track.run_start = steps.first;
    track.last_step = steps.first - 1;
    track.ended = false;
    for (std::int64_t n = steps.first; n <= steps.last; ++n) {
        if (static_cast<double>(n) * spec_.dt <= t) track.add(n, xy);  // later ones wait
    }
}

// Close a run: grid points within rounding slack after its last sample take that sample, as the
// batch resampler clamps them.
void OnlinePredictor::end_run(Track& track) {
    const StepRange steps = grid_steps(track.t, track.t, spec_.dt);
    for (std::int64_t n = steps.first; n <= steps.last; ++n) {
        if (n > track.last_step) track.add(n, track.xy);
    }
    track.ended = true;
}

// Largest step at or before t at which every agent's presence is known.
std::int64_t OnlinePredictor::newest_complete_step(double t) const {
    std::int64_t step = grid_steps(t, t, spec_.dt).last;
    for (const auto& [name, track] : agents_) {
        if (track.ended) continue;
        const std::int64_t too_young = track.run_start + spec_.t_obs - 2;
        step = std::min(step, std::max(track.last_step, too_young));
    }
    return step;
}

void OnlinePredictor::predict_at(std::int64_t step) {
    const std::int64_t t_obs = spec_.t_obs;
    results_.step = step;
    results_.t0 = static_cast<double>(step) * spec_.dt;
    windows_.clear();
    for (const auto& [name, track] : agents_) {  // sorted ids: the batch path's agent order
        bool full = true;
        for (std::int64_t n = step - t_obs + 1; full && n <= step; ++n) full = track.has(n);
        if (!full) continue;
        results_.agent_ids.push_back(name);
        for (std::int64_t n = step - t_obs + 1; n <= step; ++n) windows_.push_back(track.at(n));
    }
    const std::size_t count = results_.agent_ids.size();
    scenes_.resize(count);
    for (std::size_t i = 0; i < count; ++i) {
        scenes_[i] = Scene{windows_.data() + i * t_obs, static_cast<std::size_t>(t_obs),
                           windows_.data(), count, static_cast<std::ptrdiff_t>(i)};
    }
    while (results_.predictions.size() < count) {
        if (spare_.empty()) {
            results_.predictions.emplace_back();
        } else {
            results_.predictions.push_back(std::move(spare_.back()));
            spare_.pop_back();
        }
    }
    predictor_.predict(scenes_.data(), count, results_.predictions.data(), options_.top_k);
}

// Forget long-silent agents whose points are all at or before the newest complete step. (The
// ring needs no pruning: slots are overwritten, and each holds its step.)
void OnlinePredictor::prune(std::int64_t step, double t) {
    keep_from_ = step - spec_.t_obs + 2;
    for (auto it = agents_.begin(); it != agents_.end();) {
        const Track& track = it->second;
        const bool silent = t - track.t >= options_.forget_after;
        it = (silent && track.ended && track.last_step <= step) ? agents_.erase(it) : std::next(it);
    }
}

void OnlinePredictor::recycle_results() {
    results_.agent_ids.clear();
    while (!results_.predictions.empty()) {
        spare_.push_back(std::move(results_.predictions.back()));
        results_.predictions.pop_back();
    }
}

std::vector<std::string> OnlinePredictor::tracked_agents() const {
    std::vector<std::string> names;
    for (const auto& entry : agents_) names.push_back(entry.first);
    return names;
}

std::size_t OnlinePredictor::buffered_points() const {
    std::size_t total = 0;
    for (const auto& entry : agents_) {
        for (const std::int64_t s : entry.second.steps) total += (s != kNoStep && s >= keep_from_);
    }
    return total;
}

}  // namespace gcf
