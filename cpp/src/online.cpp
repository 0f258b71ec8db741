#include "gcf/online.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf {

void OnlinePredictor::Track::push(Point p) {
    if (size < ring.size()) {
        ring[(head + size++) % ring.size()] = p;
    } else {
        ring[head] = p;  // overwrite the oldest
        head = (head + 1) % ring.size();
    }
}

OnlinePredictor::OnlinePredictor(const Predictor& predictor, OnlineOptions options)
    : predictor_(predictor), spec_(predictor.spec()), options_(options) {
    if (!(options_.forget_after > 0)) throw Error("forget_after must be a positive number of seconds");
}

void OnlinePredictor::reset() {
    agents_.clear();
    last_time_ = -std::numeric_limits<double>::infinity();
    last_predicted_ = std::numeric_limits<std::int64_t>::min();
    recycle_results();
}

void OnlinePredictor::recycle_results() {
    results_.agent_ids.clear();
    while (!results_.predictions.empty()) {
        spare_.push_back(std::move(results_.predictions.back()));
        results_.predictions.pop_back();
    }
}

const StepPredictions& OnlinePredictor::update(double t, const std::vector<std::string>& ids,
                                               const std::vector<Point>& xy) {
    if (ids.size() != xy.size()) {
        throw Error("update: " + std::to_string(ids.size()) + " ids but " +
                    std::to_string(xy.size()) + " positions");
    }
    return update(t, ids.data(), xy.data(), ids.size());
}

void OnlinePredictor::validate(double t, const std::string* ids, const Point* xy,
                               std::size_t count) {
    if (!std::isfinite(t)) throw Error("update: time is not finite (" + detail::py_str(t) + ")");
    if (t < last_time_) {
        throw Error("update: time " + detail::py_g(t) + " s is before the previous update at " +
                    detail::py_g(last_time_) + " s");
    }
    grid_steps(t, t, spec_.dt);  // throws for times the grid cannot index
    if (count > 0 && (ids == nullptr || xy == nullptr)) throw Error("update: null ids or positions");
    order_.resize(count);
    for (std::size_t i = 0; i < count; ++i) {
        order_[i] = i;
        if (ids[i].empty()) throw Error("update: empty agent id");
        if (!std::isfinite(xy[i].x) || !std::isfinite(xy[i].y)) {
            throw Error("update: agent " + detail::py_repr(ids[i]) + " position is not finite (" +
                        detail::py_str(xy[i].x) + ", " + detail::py_str(xy[i].y) + ")");
        }
        const auto it = agents_.find(ids[i]);
        const bool clash = it != agents_.end() && it->second.last_t == t &&
                           (it->second.last_p.x != xy[i].x || it->second.last_p.y != xy[i].y);
        if (clash) {
            throw Error("agent " + detail::py_repr(ids[i]) + " has two different positions at time " +
                        detail::py_g(t));
        }
    }
    std::sort(order_.begin(), order_.end(),
              [&](std::size_t a, std::size_t b) { return ids[a] < ids[b]; });
    for (std::size_t i = 1; i < count; ++i) {
        const std::size_t a = order_[i - 1], b = order_[i];
        if (ids[a] == ids[b] && (xy[a].x != xy[b].x || xy[a].y != xy[b].y)) {
            throw Error("agent " + detail::py_repr(ids[a]) +
                        " has two different positions at time " + detail::py_g(t));
        }
    }
}

void OnlinePredictor::observe(Track& track, bool is_new, double t, Point p) {
    const double dt = spec_.dt;
    if (!is_new && t == track.last_t) return;  // an exact repeat (checked in validate)
    if (is_new || is_gap(t - track.last_t, dt)) {
        track.clear_history();
        track.next_step = grid_steps(t, t, dt).first;
        is_new = true;
    }
    // Interpolate between the previous sample and this one, exactly as interpolate_at does
    // between bracketing samples; a first sample stands alone.
    const double times[2] = {track.last_t, t};
    const Point points[2] = {track.last_p, p};
    const StepRange steps{track.next_step, grid_steps(t, t, dt).last};
    for (std::int64_t n = steps.first; n <= steps.last; ++n) {
        const double grid_t = static_cast<double>(n) * dt;
        track.push(is_new ? p : interpolate_at(times, points, 2, grid_t));
    }
    if (!steps.empty()) track.next_step = steps.last + 1;
    track.last_t = t;
    track.last_p = p;
}

const StepPredictions& OnlinePredictor::update(double t, const std::string* ids, const Point* xy,
                                               std::size_t count) {
    validate(t, ids, xy, count);
    for (std::size_t i = 0; i < count; ++i) {
        auto it = agents_.find(ids[i]);
        const bool is_new = it == agents_.end();
        if (is_new) {
            it = agents_.emplace(ids[i], Track{}).first;
            it->second.ring.resize(static_cast<std::size_t>(spec_.t_obs));
        }
        observe(it->second, is_new, t, xy[i]);
    }
    last_time_ = t;
    for (auto it = agents_.begin(); it != agents_.end();) {
        it = (t - it->second.last_t > options_.forget_after) ? agents_.erase(it) : std::next(it);
    }
    recycle_results();
    const std::int64_t step = grid_steps(t, t, spec_.dt).last;
    if (step > last_predicted_) {
        last_predicted_ = step;
        predict_at(step);
    }
    return results_;
}

void OnlinePredictor::predict_at(std::int64_t step) {
    const std::size_t t_obs = static_cast<std::size_t>(spec_.t_obs);
    results_.step = step;
    results_.t0 = static_cast<double>(step) * spec_.dt;
    windows_.clear();
    for (const auto& [id, track] : agents_) {
        if (track.size < t_obs || track.next_step != step + 1) continue;
        results_.agent_ids.push_back(id);
        for (std::size_t i = 0; i < t_obs; ++i) windows_.push_back(track.at(i));
    }
    const std::size_t n = results_.agent_ids.size();
    scenes_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        scenes_[i] = Scene{windows_.data() + i * t_obs, t_obs, windows_.data(), n,
                           static_cast<std::ptrdiff_t>(i)};
    }
    while (results_.predictions.size() < n) {
        if (spare_.empty()) {
            results_.predictions.emplace_back();
        } else {
            results_.predictions.push_back(std::move(spare_.back()));
            spare_.pop_back();
        }
    }
    predictor_.predict(scenes_.data(), n, results_.predictions.data());
}

}  // namespace gcf
