// gcf::OnlinePredictor: frame-by-frame prediction that matches the batch path number for number
// (mirrors gcf_rt/online.py).
//
// Frames arrive at any rate; each agent's samples are resampled onto the model grid n * dt with
// the batch formula (interpolate_at between consecutive samples, is_gap to split runs). A grid
// step is *complete* once every agent's presence at it is known: the agent has a sample at or
// after it, its run has ended (its silence already exceeds the gap limit), or it is too young to
// have a full history there. Only then are the candidate neighbours those of the batch path, so an
// agent that drops out delays the output by at most about one model step.
//
// Memory is bounded: each agent keeps its newest raw sample and a ring of t_obs + 4 grid points
// keyed by step; agents silent for forget_after seconds whose run has ended are dropped.
#pragma once

#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "gcf/predictor.hpp"

namespace gcf {

struct OnlineOptions {
    // Seconds an agent may stay silent before it is forgotten; must exceed the gap limit
    // dt * (1 + kGapTolerance), or an agent the batch path still interpolates across would go.
    double forget_after = 2.0;
    int top_k = 0;  // modes per prediction, as Predictor::predict takes it (0 = the model's)
};

// Predictions at one grid step, one per agent with a full history there, in agent id order.
struct StepPredictions {
    std::int64_t step = 0;  // grid step of the last observation
    double t0 = 0.0;        // step * dt, seconds
    std::vector<std::string> agent_ids;
    std::vector<Prediction> predictions;  // predictions[i] belongs to agent_ids[i]

    std::size_t size() const { return agent_ids.size(); }
    bool empty() const { return agent_ids.empty(); }
};

class OnlinePredictor {
public:
    // `predictor` must outlive this object; it may be shared with other threads and streams.
    explicit OnlinePredictor(const Predictor& predictor, OnlineOptions options = {});

    // Adds the frame at time t (seconds, strictly later than the previous frame): agents ids[i]
    // at world positions xy[i]. Returns the predictions at the newest complete grid step when
    // this frame completes a new one, and an empty result otherwise. The reference stays valid
    // until the next call; its buffers are reused. Bad input throws gcf::Error before any state
    // changes.
    const StepPredictions& update(double t, const std::string* ids, const Point* xy,
                                  std::size_t count);
    const StepPredictions& update(double t, const std::vector<std::string>& ids,
                                  const std::vector<Point>& xy);

    std::vector<std::string> tracked_agents() const;  // sorted
    std::size_t buffered_points() const;              // grid points held over all agents

private:
    // One agent: its newest raw sample and its grid points still needed. Runs split by gaps
    // share the ring: two runs always leave a grid step between them, so a window of
    // consecutive steps never spans two runs.
    struct Track {
        double t = 0.0;
        Point xy;
        std::int64_t run_start = 0;
        std::int64_t last_step = 0;  // newest grid step with a point in this run
        bool ended = false;
        std::vector<Point> points;        // ring, slot = step mod size
        std::vector<std::int64_t> steps;  // step held by each slot (kNoStep when none)

        void add(std::int64_t step, Point p);
        bool has(std::int64_t step) const;
        Point at(std::int64_t step) const { return points[slot(step)]; }
        std::size_t slot(std::int64_t step) const;
    };

    void check_frame(double t, const std::string* ids, const Point* xy, std::size_t count);
    void add_sample(const std::string& name, double t, Point xy);
    void start_run(Track& track, double t, Point xy);
    void end_run(Track& track);
    std::int64_t newest_complete_step(double t) const;
    void predict_at(std::int64_t step);  // fills results_
    void prune(std::int64_t step, double t);
    void recycle_results();  // empties results_, keeping its buffers in spare_

    const Predictor& predictor_;
    SceneSpec spec_;
    OnlineOptions options_;
    std::map<std::string, Track, std::less<>> agents_;
    double t_now_ = -std::numeric_limits<double>::infinity();
    std::optional<std::int64_t> last_emitted_;
    std::int64_t keep_from_ = std::numeric_limits<std::int64_t>::min();  // oldest step still needed
    // Reused across calls so that steady-state frames do not allocate.
    std::vector<std::size_t> order_;
    std::vector<Point> windows_;
    std::vector<Scene> scenes_;
    StepPredictions results_;
    std::vector<Prediction> spare_;
};

}  // namespace gcf
