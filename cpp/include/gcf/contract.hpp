// The scene contract, in one place, mirroring gcf_rt function by function:
//   spec.py      -> SceneSpec
//   tracks.py    -> TrackTable, table_from_rows
//   grid.py      -> grid_steps, grid_time(s), is_gap, interpolate_at, resample, prediction_time
//   scene.py     -> mean_distance, select_neighbors, scene_steps/scenes_at (build_scenes), assemble
//   normalize.py -> TargetFrame
//   heading.py   -> last_motion_heading, path_headings
// Everything is world frame, metres, seconds, double precision; only the model inputs written by
// `assemble` are float32. Keep this file and the Python side by side when changing either.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace gcf {

struct Point {
    double x = 0.0;
    double y = 0.0;
};

// ---- spec.py -----------------------------------------------------------------------------------

// Time base and neighbourhood of one scene. n_max counts neighbour slots including slot 0 for the
// target itself when target_as_neighbor is set.
struct SceneSpec {
    double dt = 0.4;
    int t_obs = 8;
    int t_pred = 12;
    int n_max = 32;
    double radius = 30.0;
    bool target_as_neighbor = true;

    void validate() const;  // throws gcf::Error, like SceneSpec.__post_init__
    int neighbor_slots() const { return target_as_neighbor ? n_max - 1 : n_max; }
};

// ---- tracks.py and grid.py ---------------------------------------------------------------------

// A sample interval may exceed the model step by this fraction (timestamp jitter) and still be
// interpolated; anything longer is a gap that splits the track.
inline constexpr double kGapTolerance = 0.01;
// Grid snapping slack, in grid units, for times that are a rounding error off a grid point.
inline constexpr double kGridEps = 1e-6;

// Times (seconds) must lie within this of 0, so that grid steps stay exact for any model step
// down to 1 ms (tracks.MAX_TIME_S).
inline constexpr double kMaxTimeS = 1e12;
// Why a time (seconds) is refused, or nullopt: not finite, or beyond kMaxTimeS.
std::optional<std::string> time_problem(double seconds);

// Grid steps n with t_first <= time_origin + n * dt <= t_last (up to kGridEps), inclusive.
struct StepRange {
    std::int64_t first = 0;
    std::int64_t last = -1;
    bool empty() const { return last < first; }
    std::int64_t size() const { return empty() ? 0 : last - first + 1; }
};
StepRange grid_steps(double t_first, double t_last, double dt, double time_origin = 0.0);

// The time of grid step n: time_origin + n * dt, the one formula of both runtimes (grid_times;
// with origin 0 exactly n * dt).
double grid_time(std::int64_t step, double dt, double time_origin = 0.0);

// `at` (seconds) as a prediction instant: any finite time within kMaxTimeS of 0, else gcf::Error
// with field "at". A prediction from `at` resamples onto the grid anchored there (time_origin =
// at, step 0).
double prediction_time(double at);

// True when two consecutive samples are too far apart to interpolate between.
bool is_gap(double interval, double dt);

// Linear interpolation of samples (t[n] ascending, p[n]) at grid_t, between bracketing samples;
// clamped at both ends. A grid time that falls on a sample returns that sample exactly.
Point interpolate_at(const double* t, const Point* p, std::size_t n, double grid_t);

// Validated raw rows. time in seconds; agent indexes agent_names (the ids exactly as written,
// sorted as strings like np.unique); line is each row's source line, for messages.
struct TrackTable {
    std::vector<double> time;
    std::vector<std::int64_t> agent;
    std::vector<Point> xy;
    std::vector<std::string> agent_names;
    std::vector<std::int64_t> line;
    std::string source;
    std::int64_t dropped_duplicates = 0;

    std::size_t size() const { return time.size(); }
    // Row indices by agent, then time, ties in row order (np.lexsort((time, agent))).
    std::vector<std::size_t> order() const;
    // Median positive sampling interval within agents, in seconds (nullopt if unknowable).
    std::optional<double> median_interval() const;
};

// Validate raw rows (time in seconds) like table_from_arrays: rejects NaN/inf, times beyond
// kMaxTimeS (the first bad row; time, x, y within it) and duplicate (time, agent) rows with
// different positions; drops exact duplicates and counts them. Error fields are "time", "x",
// "y". lines defaults to 1..n.
TrackTable table_from_rows(std::vector<double> time, const std::vector<std::string>& agent,
                           std::vector<Point> xy, std::string source = "<arrays>",
                           std::vector<std::int64_t> lines = {});

// The end of table_from_rows for checked rows whose ids are already interned: rows.agent[i]
// indexes `names` (any order); codes are renumbered in sorted-id order, then duplicates go.
TrackTable table_from_codes(TrackTable rows, std::vector<std::string> names);

// Tracks on the grid t = time_origin + n * dt: contiguous segments, possibly several per agent,
// in segment order (agent code, then start). Segment s covers steps start[s] .. start[s] +
// length[s] - 1; its points are xy[offset[s] .. offset[s] + length[s]).
struct GridTracks {
    double dt = 0.0;
    double time_origin = 0.0;  // seconds: the time of grid step 0
    std::vector<std::int64_t> agent;
    std::vector<std::int64_t> start;
    std::vector<std::int64_t> length;
    std::vector<std::int64_t> offset;
    std::vector<Point> xy;
    std::vector<std::string> agent_names;

    std::size_t segments() const { return agent.size(); }
    std::int64_t end(std::size_t s) const { return start[s] + length[s] - 1; }
    double time(std::int64_t step) const { return grid_time(step, dt, time_origin); }
    // First of the points of segment s from grid step first_step on (caller checks coverage).
    const Point* window(std::size_t s, std::int64_t first_step) const {
        return xy.data() + offset[s] + (first_step - start[s]);
    }
};

// Refuses a dt_in (seconds) that is not a positive number, and input sampled more coarsely than
// dt by dt_in or by the table's median interval (check_sampling).
void check_sampling(const TrackTable& table, double dt, std::optional<double> dt_in);

// Resample every agent onto time_origin + n * dt by linear interpolation; gaps (is_gap) split
// segments. dt_in (seconds), if given, only serves check_sampling. A batch without a prediction
// time keeps origin 0, so that its grid does not depend on where the file starts.
GridTracks resample(const TrackTable& table, double dt, std::optional<double> dt_in = std::nullopt,
                    double time_origin = 0.0);

// ---- scene.py ----------------------------------------------------------------------------------

// numpy's pairwise summation (what np.sum / np.mean do along a contiguous axis); a plain loop can
// differ in the last bit, which would move radius and tie decisions.
double numpy_sum(const double* values, std::size_t n);

// Eq. (2): mean Euclidean distance between two histories of t_obs points, world frame, summed
// with numpy_sum so that radius and tie decisions match bit for bit. per_step is scratch.
double mean_distance(const Point* a, const Point* b, int t_obs, std::vector<double>& per_step);

// Reusable buffers for select_neighbors, so that steady-state calls do not allocate.
struct SelectionScratch {
    std::vector<double> per_step;
    std::vector<double> distance;
    std::vector<std::size_t> inside;
};

// Pick the target's neighbours among candidates [n][t_obs]: those with mean_distance < radius,
// nearest first, ties by candidate index, at most spec.neighbor_slots(). self_index (or -1) is the
// target's own row, never its own neighbour. Writes the chosen indices to `chosen` (cleared
// first) and returns how many inside the radius did not fit.
std::int64_t select_neighbors(const Point* target, const Point* candidates, std::size_t n,
                              std::ptrdiff_t self_index, const SceneSpec& spec,
                              SelectionScratch& scratch, std::vector<std::int64_t>& chosen);

// The grid steps build_scenes visits by default, ascending: those where some segment has a full
// window (only covered steps, however far apart in time the tracks lie).
std::vector<std::int64_t> scene_steps(const GridTracks& tracks, const SceneSpec& spec);

// All scenes whose last observation is grid step `step`. Candidates are the segments covering the
// whole window (segment order); every candidate is also a target, so scene i is target windows
// row i with all rows as candidates and self_index i.
struct StepScenes {
    std::int64_t step = 0;
    std::vector<std::size_t> segments;
    std::vector<Point> windows;  // [segments.size()][t_obs]
};
StepScenes scenes_at(const GridTracks& tracks, const SceneSpec& spec, std::int64_t step);

// ---- normalize.py ------------------------------------------------------------------------------

inline constexpr const char* kConvention = "gcf-target-frame";
inline constexpr int kConventionVersion = 1;
// A target that moved less than this (metres) over its history has no heading: rotation 0.
inline constexpr double kStationaryEps = 1e-3;

// Per-scene translation and rotation into the target's frame, and back. Forward subtracts the
// last observed target point (the origin, double precision for UTM-scale coordinates), then
// rotates by -theta so that the first observed point lies on +x. inverse undoes both.
struct TargetFrame {
    Point origin;
    double cos = 1.0;
    double sin = 0.0;

    static TargetFrame fit(const Point* target_obs, int t_obs);
    Point forward(Point p) const;
    Point inverse(Point q) const;
};

// Model inputs of one scene (assemble + normalize): target [t_obs][2], neighbours
// [n_max][t_obs][2] with the target in slot 0 when target_as_neighbor, then `chosen`, zero
// padding; mask [n_max] (1 = real). Throws gcf::Error where float32 would overflow to inf.
void assemble(const Point* target, const Point* candidates, const std::vector<std::int64_t>& chosen,
              const TargetFrame& frame, const SceneSpec& spec, float* target_out,
              float* neighbors_out, std::uint8_t* mask_out);

// ---- heading.py --------------------------------------------------------------------------------

// A heading is a direction of travel in the world frame: radians from +x towards +y, atan2 of a
// step. A step shorter than kStationaryEps has no direction of its own and keeps the one before.

// The direction of the history's [t_obs] last step of at least kStationaryEps; 0 if it never
// moved (as the target frame takes rotation 0).
double last_motion_heading(const Point* history, int t_obs);

// Headings out[modes][steps] of predicted paths [modes][steps] after `history` [t_obs]: each
// point's direction from the point before it (for the first, the last observed point); where no
// step of a path so far was long enough, the history's last_motion_heading.
void path_headings(const Point* history, int t_obs, const Point* paths, int modes, int steps,
                   double* out);

}  // namespace gcf
