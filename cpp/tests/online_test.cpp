// gcf::OnlinePredictor against the batch path: frame by frame, the scenes and predictions at each
// completed step equal those of resample + scenes_at + predict, bit for bit, also with jitter,
// dropped samples, gaps and coarse input; plus forgetting, bounded memory and refusals.
// Arguments: model path [, track CSV to replay].
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "check.hpp"
#include "gcf/online.hpp"
#include "gcf/track_csv.hpp"
#include "scene_fixtures.hpp"

using namespace gcf;
using namespace gcf::test;

namespace {

const Predictor& shared_predictor() {
    static const Predictor predictor(args().at(0));
    return predictor;
}

// Agents crossing a 40 m square at 10 Hz, entering and leaving at different times.
TrackTable synthetic_table(unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<double> t;
    std::vector<std::string> ids;
    std::vector<Point> xy;
    for (int a = 0; a < 14; ++a) {
        const int first = static_cast<int>(u(rng) * 60),
                  frames = 30 + static_cast<int>(u(rng) * 90);
        Point p{u(rng) * 40 - 20, u(rng) * 40 - 20};
        const Point v{u(rng) * 2.4 - 1.2, u(rng) * 2.4 - 1.2};
        const bool parked = a == 3;  // a stationary agent
        for (int f = first; f < first + frames; ++f) {
            t.push_back(0.1 * f);
            ids.push_back("agent" + std::to_string(a));
            xy.push_back(p);
            if (!parked) p = {p.x + 0.1 * v.x, p.y + 0.1 * v.y};
        }
    }
    return table_from_rows(t, ids, xy);
}

// Jitter frame times, drop 10% of samples, cut a gap into every third agent, keep every
// `every`-th frame: the hostile stream of test_online.py.
TrackTable degraded(const TrackTable& table, int every, double gap) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<double> frames(table.time);
    std::sort(frames.begin(), frames.end());
    frames.erase(std::unique(frames.begin(), frames.end()), frames.end());
    std::map<double, double> jitter;
    for (std::size_t i = 0; i < frames.size(); i += static_cast<std::size_t>(every)) {
        jitter[frames[i]] = u(rng) * 0.04 - 0.02;
    }
    std::map<std::int64_t, double> middle;
    for (std::int64_t a = 0; a < static_cast<std::int64_t>(table.agent_names.size()); a += 3) {
        std::vector<double> own;
        for (std::size_t r = 0; r < table.size(); ++r)
            if (table.agent[r] == a) own.push_back(table.time[r]);
        std::sort(own.begin(), own.end());
        if (!own.empty()) middle[a] = own[own.size() / 2];
    }
    std::vector<double> t;
    std::vector<std::string> ids;
    std::vector<Point> xy;
    for (std::size_t r = 0; r < table.size(); ++r) {
        const auto j = jitter.find(table.time[r]);
        const auto m = middle.find(table.agent[r]);
        const bool in_gap = m != middle.end() && std::fabs(table.time[r] - m->second) < gap / 2;
        if (j == jitter.end() || u(rng) <= 0.1 || in_gap) continue;
        t.push_back(table.time[r] + j->second);
        ids.push_back(table.agent_names[table.agent[r]]);
        xy.push_back(table.xy[r]);
    }
    return table_from_rows(t, ids, xy);
}

struct Frame {
    double t;
    std::vector<std::string> ids;
    std::vector<Point> xy;
};

std::vector<Frame> frames_of(const TrackTable& table) {
    std::map<double, Frame> by_time;
    for (std::size_t r = 0; r < table.size(); ++r) {
        Frame& f = by_time[table.time[r]];
        f.t = table.time[r];
        f.ids.push_back(table.agent_names[table.agent[r]]);
        f.xy.push_back(table.xy[r]);
    }
    std::vector<Frame> out;
    for (auto& entry : by_time) out.push_back(std::move(entry.second));
    return out;
}

// Streams `table`; every emitted step must equal the batch scenes there. Returns steps emitted.
std::size_t check_online_matches_batch(const TrackTable& table) {
    const Predictor& p = shared_predictor();
    const SceneSpec& spec = p.spec();
    const GridTracks grid = resample(table, spec.dt, spec.dt);
    const std::vector<std::int64_t> covered = scene_steps(grid, spec);
    const std::set<std::int64_t> batch_steps(covered.begin(), covered.end());
    OnlinePredictor online(p);
    std::size_t emitted = 0;
    for (const Frame& f : frames_of(table)) {
        const StepPredictions& got = online.update(f.t, f.ids, f.xy);
        if (got.empty()) continue;
        ++emitted;
        CHECK(batch_steps.count(got.step) == 1);
        const StepScenes at = scenes_at(grid, spec, got.step);
        const std::size_t n = at.segments.size();
        CHECK(got.size() == n);
        if (got.size() != n) continue;
        std::vector<Scene> scenes;
        for (std::size_t i = 0; i < n; ++i) {
            scenes.push_back({at.windows.data() + i * spec.t_obs, std::size_t(spec.t_obs),
                              at.windows.data(), n, std::ptrdiff_t(i)});
            CHECK(got.agent_ids[i] == grid.agent_names[grid.agent[at.segments[i]]]);
        }
        std::vector<Prediction> want(n);
        p.predict(scenes.data(), n, want.data());
        for (std::size_t i = 0; i < n; ++i) CHECK(same(got.predictions[i], want[i]));
    }
    CHECK(emitted * 2 >= batch_steps.size());  // online output must not skip most steps
    return emitted;
}

}  // namespace

TEST(online_equals_batch_on_clean_frames) {
    CHECK(check_online_matches_batch(synthetic_table(11)) > 10);
    if (args().size() > 1) check_online_matches_batch(read_tracks_csv(args()[1]));
}

TEST(online_equals_batch_with_jitter_dropouts_gaps_and_coarse_input) {
    const double gap = 2.5 * shared_predictor().spec().dt;
    for (const int every : {1, 3}) {
        const TrackTable table = degraded(synthetic_table(12), every, gap);
        const GridTracks grid = resample(table, shared_predictor().spec().dt);
        std::set<std::int64_t> agents(grid.agent.begin(), grid.agent.end());
        CHECK(grid.segments() > agents.size());  // some gap split a track
        check_online_matches_batch(table);
        if (args().size() > 1)
            check_online_matches_batch(degraded(read_tracks_csv(args()[1]), every, gap));
    }
}

TEST(silent_agents_are_forgotten) {
    OnlinePredictor online(shared_predictor(), OnlineOptions{1.5});
    const TrackTable table = synthetic_table(13);
    for (const Frame& f : frames_of(table)) online.update(f.t, f.ids, f.xy);
    CHECK(!online.tracked_agents().empty());
    const double last = *std::max_element(table.time.begin(), table.time.end());
    online.update(last + 1.0, {}, {});
    online.update(last + 2.0, {}, {});
    CHECK(online.tracked_agents().empty());
    CHECK(online.buffered_points() == 0);
}

TEST(buffer_stays_bounded_on_a_fast_stream) {
    OnlinePredictor online(shared_predictor());
    const std::size_t t_obs = std::size_t(shared_predictor().spec().t_obs);
    std::size_t worst = 0, predictions = 0;
    const std::vector<std::string> car{"car"};
    for (int i = 0; i < 3000; ++i) {  // 100 Hz for 30 s, one agent driving
        const double t = i * 0.01;
        predictions += online.update(t, car, {{25.0 * t, 0.0}}).size();
        worst = std::max(worst, online.buffered_points());
    }
    CHECK(worst <= t_obs + 3);
    CHECK(predictions > 0);
}

TEST(bad_frames_are_refused_like_bad_rows) {
    OnlinePredictor online(shared_predictor());
    const double nan = std::numeric_limits<double>::quiet_NaN();
    online.update(1.0, {"a"}, {{0.0, 0.0}});
    CHECK_THROWS(online.update(1.0, {"a"}, {{1.0, 0.0}}), "later than the previous frame");
    CHECK_THROWS(online.update(nan, {"a"}, {{1.0, 0.0}}), "must be finite");
    CHECK_THROWS(online.update(2.0, {"a"}, {{nan, 0.0}}), "field 'x': not a finite number (nan)");
    CHECK_THROWS(online.update(2.1, {"a", "a"}, {{0.0, 0.0}, {1.0, 0.0}}),
                 "two different positions");
    CHECK_THROWS(online.update(2.2, {"a"}, {}), "different lengths");
    CHECK_THROWS(online.update(1e300, {"a"}, {{0.0, 0.0}}), "too far from 0");
    // None of the refused frames moved time on; an exact repeat within a frame is fine.
    online.update(2.0, {"a", "a"}, {{5.0, 0.0}, {5.0, 0.0}});
    CHECK(online.tracked_agents() == std::vector<std::string>{"a"});
    CHECK_THROWS(OnlinePredictor(shared_predictor(), OnlineOptions{shared_predictor().spec().dt}),
                 "gap limit");
}

// Issue 17, class 13: a bad top_k is refused when the stream is set up, not at the first step.
TEST(bad_top_k_is_refused_at_construction) {
    for (const int top_k : {-1, shared_predictor().modes() + 1}) {
        OnlineOptions options;
        options.top_k = top_k;
        CHECK_THROWS(OnlinePredictor(shared_predictor(), options), "top_k must be between 1");
    }
}
