// The scene contract; see contract.hpp for the map to gcf_rt. Formulas follow the Python
// operation by operation (same order of floating-point operations), so that both runtimes agree
// to rounding, and on every threshold decision.
#include "gcf/contract.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <utility>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf {
namespace {

// Grid steps must stay exactly representable as int64 and as doubles.
constexpr double kMaxGridStep = 4503599627370496.0;  // 2^52

// Row order of np.lexsort((time, agent)): by agent, then time, ties in row order.
std::vector<std::size_t> agent_time_order(const std::vector<double>& time,
                                          const std::vector<std::int64_t>& agent) {
    std::vector<std::size_t> order(time.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    // The row index breaks ties, which is stable_sort's order without its n-element buffer.
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        if (agent[a] != agent[b]) return agent[a] < agent[b];
        return time[a] != time[b] ? time[a] < time[b] : a < b;
    });
    return order;
}

// numpy's pairwise_sum: sequential below 8 values, 8 interleaved accumulators up to 128, halves
// above (numpy/_core/src/umath/loops_utils.h.src).
double pairwise_sum(const double* a, std::size_t n) {
    if (n < 8) {
        double res = -0.0;
        for (std::size_t i = 0; i < n; ++i) res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8];
        for (int j = 0; j < 8; ++j) r[j] = a[j];
        std::size_t i = 8;
        for (; i < n - (n % 8); i += 8) {
            for (int j = 0; j < 8; ++j) r[j] += a[i + j];
        }
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; ++i) res += a[i];
        return res;
    }
    std::size_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
}

// Doubles at or beyond this round to infinity in float32 (FLT_MAX plus half an ulp).
constexpr double kFloatOverflow = 0x1.ffffffp127;

// The float32 model input; false where numpy's astype(float32) would give inf (converting such
// a double is undefined behaviour in C++).
bool to_model_float(double value, float& out) {
    if (!(std::fabs(value) < kFloatOverflow)) return false;
    out = static_cast<float>(value);
    return true;
}

}  // namespace

// ---- spec.py -----------------------------------------------------------------------------------

void SceneSpec::validate() const {
    const auto text = [this] {
        return "SceneSpec(dt=" + detail::py_str(dt) + ", t_obs=" + std::to_string(t_obs) +
               ", t_pred=" + std::to_string(t_pred) + ", n_max=" + std::to_string(n_max) +
               ", radius=" + detail::py_str(radius) +
               ", target_as_neighbor=" + (target_as_neighbor ? "True" : "False") + ")";
    };
    // A finite dt, as SceneSpec.__post_init__ asks: the grid arithmetic needs it.
    if (!(dt > 0 && std::isfinite(dt) && t_obs >= 2 && t_pred >= 1 && radius > 0)) {
        throw Error("invalid scene spec " + text());
    }
    if (n_max < (target_as_neighbor ? 2 : 1)) {
        throw Error("n_max=" + std::to_string(n_max) + " leaves no neighbour slot");
    }
}

// ---- tracks.py and grid.py ---------------------------------------------------------------------

StepRange grid_steps(double t_first, double t_last, double dt, double time_origin) {
    const double first = (t_first - time_origin) / dt, last = (t_last - time_origin) / dt;
    for (const auto& [t, steps] : {std::pair{t_first, first}, std::pair{t_last, last}}) {
        if (!(std::fabs(steps) < kMaxGridStep)) {  // NaN too
            throw Error("time " + detail::py_g(t) + " s is too far from " +
                        detail::py_g(time_origin) + " s for a grid of step " + detail::py_g(dt) +
                        " s");
        }
    }
    return {static_cast<std::int64_t>(std::ceil(first - kGridEps)),
            static_cast<std::int64_t>(std::floor(last + kGridEps))};
}

double grid_time(std::int64_t step, double dt, double time_origin) {
    return time_origin + static_cast<double>(step) * dt;
}

double prediction_time(double at) {
    if (!(std::fabs(at) <= kMaxTimeS)) {  // NaN too
        throw Error("prediction time " + detail::py_g(at) + " s must be a finite number within " +
                        detail::py_g(kMaxTimeS) + " s of 0",
                    std::nullopt, std::nullopt, "at");
    }
    return at;
}

bool is_gap(double interval, double dt) {
    return interval > dt * (1.0 + kGapTolerance);
}

Point interpolate_at(const double* t, const Point* p, std::size_t n, double grid_t) {
    if (n == 1) return p[0];
    // hi = clip(searchsorted(t, grid_t, side="right"), 1, n - 1)
    std::size_t hi = static_cast<std::size_t>(std::upper_bound(t, t + n, grid_t) - t);
    hi = std::clamp<std::size_t>(hi, 1, n - 1);
    const std::size_t lo = hi - 1;
    const double w = std::clamp((grid_t - t[lo]) / (t[hi] - t[lo]), 0.0, 1.0);
    if (w == 1.0) return p[hi];
    return {p[lo].x + w * (p[hi].x - p[lo].x), p[lo].y + w * (p[hi].y - p[lo].y)};
}

std::vector<std::size_t> TrackTable::order() const {
    return agent_time_order(time, agent);
}

std::optional<double> TrackTable::median_interval() const {
    const auto order = this->order();
    std::vector<double> steps;
    for (std::size_t i = 1; i < order.size(); ++i) {
        const double step = time[order[i]] - time[order[i - 1]];
        if (agent[order[i]] == agent[order[i - 1]] && step > 0) steps.push_back(step);
    }
    if (steps.empty()) return std::nullopt;
    std::sort(steps.begin(), steps.end());
    const std::size_t mid = steps.size() / 2;
    return steps.size() % 2 ? steps[mid] : (steps[mid - 1] + steps[mid]) / 2.0;
}

namespace {

// _drop_duplicates: rows with the same (agent, time) must agree; exact repeats are dropped.
void drop_duplicates(TrackTable& table) {
    const auto order = agent_time_order(table.time, table.agent);
    std::vector<bool> repeat(order.size(), false);
    bool any = false;
    for (std::size_t i = 1; i < order.size(); ++i) {
        const std::size_t a = order[i - 1], b = order[i];
        if (table.time[a] != table.time[b] || table.agent[a] != table.agent[b]) continue;
        if (table.xy[a].x != table.xy[b].x || table.xy[a].y != table.xy[b].y) {
            throw Error("agent " + detail::py_repr(table.agent_names[table.agent[a]]) +
                            " has two different positions at time " + detail::py_g(table.time[a]) +
                            " (also line " + std::to_string(table.line[a]) + ")",
                        table.source, table.line[b], "time");
        }
        repeat[i] = any = true;
    }
    if (!any) return;
    TrackTable kept;
    for (std::size_t i = 0; i < order.size(); ++i) {
        if (repeat[i]) continue;
        kept.time.push_back(table.time[order[i]]);
        kept.agent.push_back(table.agent[order[i]]);
        kept.xy.push_back(table.xy[order[i]]);
        kept.line.push_back(table.line[order[i]]);
    }
    table.dropped_duplicates = static_cast<std::int64_t>(order.size() - kept.time.size());
    table.time = std::move(kept.time);
    table.agent = std::move(kept.agent);
    table.xy = std::move(kept.xy);
    table.line = std::move(kept.line);
}

}  // namespace

std::optional<std::string> time_problem(double seconds) {
    if (!std::isfinite(seconds)) return "not a finite number (" + detail::py_str(seconds) + ")";
    if (std::fabs(seconds) > kMaxTimeS) {
        return "time " + detail::py_g(seconds) + " s is more than " + detail::py_g(kMaxTimeS) +
               " s from 0";
    }
    return std::nullopt;
}

TrackTable table_from_rows(std::vector<double> time, const std::vector<std::string>& agent,
                           std::vector<Point> xy, std::string source,
                           std::vector<std::int64_t> lines) {
    if (time.size() != agent.size() || time.size() != xy.size()) {
        throw Error("time, agent and xy have different lengths (" + std::to_string(time.size()) +
                        ", " + std::to_string(agent.size()) + ", " + std::to_string(xy.size()) +
                        ")",
                    source);
    }
    if (lines.empty()) {
        lines.resize(time.size());
        std::iota(lines.begin(), lines.end(), std::int64_t{1});
    }
    for (std::size_t i = 0; i < time.size(); ++i) {  // the first bad row; time, x, y within it
        if (const auto problem = time_problem(time[i])) throw Error(*problem, source, lines[i], "time");
        for (const auto& [field, v] : {std::pair{"x", xy[i].x}, std::pair{"y", xy[i].y}}) {
            if (!std::isfinite(v)) {
                throw Error("not a finite number (" + detail::py_str(v) + ")", source, lines[i],
                            field);
            }
        }
    }
    TrackTable rows;
    std::map<std::string, std::int64_t> codes;
    std::vector<std::string> names;
    rows.agent.reserve(agent.size());
    for (const auto& id : agent) {
        const auto [it, added] = codes.try_emplace(id, static_cast<std::int64_t>(names.size()));
        if (added) names.push_back(id);
        rows.agent.push_back(it->second);
    }
    rows.time = std::move(time);
    rows.xy = std::move(xy);
    rows.line = std::move(lines);
    rows.source = std::move(source);
    return table_from_codes(std::move(rows), std::move(names));
}

TrackTable table_from_codes(TrackTable rows, std::vector<std::string> names) {
    std::vector<std::size_t> by_name(names.size());
    std::iota(by_name.begin(), by_name.end(), std::size_t{0});
    // np.unique's order: sorted ids, which for UTF-8 byte order is code point order.
    std::sort(by_name.begin(), by_name.end(),
              [&](std::size_t a, std::size_t b) { return names[a] < names[b]; });
    std::vector<std::int64_t> rank(names.size());
    rows.agent_names.clear();
    for (std::size_t r = 0; r < by_name.size(); ++r) {
        rank[by_name[r]] = static_cast<std::int64_t>(r);
        rows.agent_names.push_back(std::move(names[by_name[r]]));
    }
    for (std::int64_t& code : rows.agent) code = rank[static_cast<std::size_t>(code)];
    rows.dropped_duplicates = 0;
    drop_duplicates(rows);
    return rows;
}

void check_sampling(const TrackTable& table, double dt, std::optional<double> dt_in) {
    if (dt_in && !(*dt_in > 0 && std::isfinite(*dt_in))) {
        throw Error("input sampling interval must be a positive number of seconds, got " +
                        detail::py_str(*dt_in),
                    std::nullopt, std::nullopt, "dt_in");
    }
    for (const auto interval : {dt_in, table.median_interval()}) {
        if (interval && is_gap(*interval, dt)) {
            throw Error("input is sampled every " + detail::py_g(*interval) +
                            " s, coarser than the model step " + detail::py_g(dt) +
                            " s; check --time-unit (seconds per time unit) and --dt-in",
                        table.source);
        }
    }
}

GridTracks resample(const TrackTable& table, double dt, std::optional<double> dt_in,
                    double time_origin) {
    check_sampling(table, dt, dt_in);
    const auto order = agent_time_order(table.time, table.agent);
    std::vector<double> t;
    std::vector<Point> p;
    GridTracks out;
    out.dt = dt;
    out.time_origin = time_origin;
    out.agent_names = table.agent_names;
    const auto add_segment = [&](std::int64_t agent, std::size_t lo, std::size_t hi) {
        const StepRange steps = grid_steps(t[lo], t[hi - 1], dt, time_origin);
        if (steps.empty()) return;
        out.agent.push_back(agent);
        out.start.push_back(steps.first);
        out.length.push_back(steps.size());
        out.offset.push_back(static_cast<std::int64_t>(out.xy.size()));
        for (std::int64_t n = steps.first; n <= steps.last; ++n) {
            out.xy.push_back(interpolate_at(&t[lo], &p[lo], hi - lo, out.time(n)));
        }
    };
    for (std::size_t lo = 0; lo < order.size();) {
        const std::int64_t agent = table.agent[order[lo]];
        std::size_t hi = lo;
        t.clear();
        p.clear();
        while (hi < order.size() && table.agent[order[hi]] == agent) {
            t.push_back(table.time[order[hi]]);
            p.push_back(table.xy[order[hi]]);
            ++hi;
        }
        std::size_t seg_lo = 0;
        for (std::size_t i = 1; i < t.size(); ++i) {
            if (is_gap(t[i] - t[i - 1], dt)) {
                add_segment(agent, seg_lo, i);
                seg_lo = i;
            }
        }
        add_segment(agent, seg_lo, t.size());
        lo = hi;
    }
    return out;
}

// ---- scene.py ----------------------------------------------------------------------------------

double numpy_sum(const double* values, std::size_t n) {
    return pairwise_sum(values, n);
}

double mean_distance(const Point* a, const Point* b, int t_obs, std::vector<double>& per_step) {
    per_step.resize(static_cast<std::size_t>(t_obs));
    for (int i = 0; i < t_obs; ++i) {
        const double dx = b[i].x - a[i].x;
        const double dy = b[i].y - a[i].y;
        per_step[i] = std::sqrt(dx * dx + dy * dy);
    }
    return pairwise_sum(per_step.data(), per_step.size()) / t_obs;
}

std::int64_t select_neighbors(const Point* target, const Point* candidates, std::size_t n,
                              std::ptrdiff_t self_index, const SceneSpec& spec,
                              SelectionScratch& scratch, std::vector<std::int64_t>& chosen) {
    chosen.clear();
    scratch.distance.resize(n);
    scratch.inside.clear();
    const std::size_t t_obs = static_cast<std::size_t>(spec.t_obs);
    for (std::size_t c = 0; c < n; ++c) {
        if (static_cast<std::ptrdiff_t>(c) == self_index) continue;  // dist[self] = inf
        scratch.distance[c] =
            mean_distance(target, candidates + c * t_obs, spec.t_obs, scratch.per_step);
        if (scratch.distance[c] < spec.radius) scratch.inside.push_back(c);
    }
    // Stable argsort by distance == sort by (distance, index); std::sort does not allocate.
    const auto& dist = scratch.distance;
    std::sort(scratch.inside.begin(), scratch.inside.end(), [&](std::size_t a, std::size_t b) {
        return dist[a] != dist[b] ? dist[a] < dist[b] : a < b;
    });
    const std::size_t slots = static_cast<std::size_t>(spec.neighbor_slots());
    const std::size_t taken = std::min(slots, scratch.inside.size());
    for (std::size_t i = 0; i < taken; ++i)
        chosen.push_back(static_cast<std::int64_t>(scratch.inside[i]));
    return static_cast<std::int64_t>(scratch.inside.size() - taken);
}

std::vector<std::int64_t> scene_steps(const GridTracks& tracks, const SceneSpec& spec) {
    std::vector<std::pair<std::int64_t, std::int64_t>> covered;  // [first full window, end]
    for (std::size_t s = 0; s < tracks.segments(); ++s) {
        const std::int64_t first_end = tracks.start[s] + spec.t_obs - 1;
        if (tracks.end(s) >= first_end) covered.emplace_back(first_end, tracks.end(s));
    }
    std::sort(covered.begin(), covered.end());
    std::vector<std::int64_t> steps;
    for (const auto& [lo, hi] : covered) {
        const std::int64_t from = steps.empty() ? lo : std::max(lo, steps.back() + 1);
        for (std::int64_t n = from; n <= hi; ++n) steps.push_back(n);
    }
    return steps;
}

StepScenes scenes_at(const GridTracks& tracks, const SceneSpec& spec, std::int64_t step) {
    StepScenes out;
    out.step = step;
    const std::int64_t obs_first = step - spec.t_obs + 1;
    for (std::size_t s = 0; s < tracks.segments(); ++s) {
        if (tracks.start[s] <= obs_first && tracks.end(s) >= step) {
            out.segments.push_back(s);
            const Point* w = tracks.window(s, obs_first);
            out.windows.insert(out.windows.end(), w, w + spec.t_obs);
        }
    }
    return out;
}

// ---- normalize.py ------------------------------------------------------------------------------

TargetFrame TargetFrame::fit(const Point* target_obs, int t_obs) {
    TargetFrame frame;
    frame.origin = target_obs[t_obs - 1];
    const double fx = target_obs[0].x - frame.origin.x;
    const double fy = target_obs[0].y - frame.origin.y;
    const bool stationary = std::hypot(fx, fy) < kStationaryEps;
    const double theta = stationary ? 0.0 : std::atan2(fy, fx);
    frame.cos = std::cos(theta);
    frame.sin = std::sin(theta);
    return frame;
}

Point TargetFrame::forward(Point p) const {
    const double dx = p.x - origin.x;
    const double dy = p.y - origin.y;
    return {cos * dx + sin * dy, -sin * dx + cos * dy};
}

Point TargetFrame::inverse(Point q) const {
    return {cos * q.x - sin * q.y + origin.x, sin * q.x + cos * q.y + origin.y};
}

void assemble(const Point* target, const Point* candidates, const std::vector<std::int64_t>& chosen,
              const TargetFrame& frame, const SceneSpec& spec, float* target_out,
              float* neighbors_out, std::uint8_t* mask_out) {
    const std::size_t t_obs = static_cast<std::size_t>(spec.t_obs);
    const auto write_history = [&](const Point* history, float* out, const char* tensor) {
        for (std::size_t i = 0; i < t_obs; ++i) {
            const Point q = frame.forward(history[i]);
            if (!to_model_float(q.x, out[2 * i]) || !to_model_float(q.y, out[2 * i + 1])) {
                throw Error(std::string(tensor) + " in the target frame (float32) are not finite");
            }
        }
    };
    write_history(target, target_out, "target_obs");
    std::fill(neighbors_out, neighbors_out + static_cast<std::size_t>(spec.n_max) * t_obs * 2,
              0.0f);
    std::fill(mask_out, mask_out + spec.n_max, std::uint8_t{0});
    std::size_t slot = 0;
    if (spec.target_as_neighbor) {
        std::copy(target_out, target_out + t_obs * 2, neighbors_out);
        mask_out[slot++] = 1;
    }
    for (const std::int64_t c : chosen) {
        write_history(candidates + static_cast<std::size_t>(c) * t_obs,
                      neighbors_out + slot * t_obs * 2, "neighbor_obs");
        mask_out[slot++] = 1;
    }
}

// ---- heading.py --------------------------------------------------------------------------------

namespace {

// _carried along one sequence: from `from`, through points[0..n), the direction of each step,
// a too-short step carrying the heading before it (`before` at first). Writes each point's
// heading to out (when given) and returns the last.
double carried(Point from, const Point* points, int n, double before, double* out) {
    double heading = before;
    for (int i = 0; i < n; ++i) {
        const double dx = points[i].x - from.x, dy = points[i].y - from.y;
        if (std::hypot(dx, dy) >= kStationaryEps) heading = std::atan2(dy, dx);
        if (out) out[i] = heading;
        from = points[i];
    }
    return heading;
}

}  // namespace

double last_motion_heading(const Point* history, int t_obs) {
    return t_obs < 2 ? 0.0 : carried(history[0], history + 1, t_obs - 1, 0.0, nullptr);
}

void path_headings(const Point* history, int t_obs, const Point* paths, int modes, int steps,
                   double* out) {
    const double before = last_motion_heading(history, t_obs);
    for (int m = 0; m < modes; ++m) {
        const std::size_t first = static_cast<std::size_t>(m) * static_cast<std::size_t>(steps);
        carried(history[t_obs - 1], paths + first, steps, before, out + first);
    }
}

}  // namespace gcf
