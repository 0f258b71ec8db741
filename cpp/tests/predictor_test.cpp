// gcf::Predictor on the shipped model (path as the first argument): relations that hold for any
// gcf export (ranked distributions, invariances, batching), hostile scenes and broken models.
// No assertion depends on one model's numbers.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "check.hpp"
#include "gcf/predictor.hpp"
#include "gcf/track_prediction.hpp"
#include "onnx_props.hpp"
#include "scene_fixtures.hpp"

using namespace gcf;
using namespace gcf::test;

namespace {

const std::string& model_path() {
    return args().at(0);
}

const Predictor& shared_predictor() {
    static const Predictor predictor(model_path());
    return predictor;
}

std::string temp_path(const std::string& name) {
    return (temp_dir() / name).string();
}

std::string with_props(const std::string& name, const std::map<std::string, std::string>& props) {
    const std::string path = temp_path(name);
    copy_with_props(model_path(), path, props);
    return path;
}

bool moving(const Scene& s, double metres = 0.5) {
    const Point a = s.target[0], b = s.target[s.steps - 1];
    return std::hypot(b.x - a.x, b.y - a.y) >= metres;
}

std::vector<Point> transformed(std::vector<Point> rows, double angle, Point shift) {
    const double c = std::cos(angle), s = std::sin(angle);
    for (Point& p : rows) p = {c * p.x - s * p.y + shift.x, s * p.x + c * p.y + shift.y};
    return rows;
}

}  // namespace

TEST(loads_metadata_once) {
    const Predictor& p = shared_predictor();
    const ModelMetadata& m = p.metadata();
    CHECK(m.schema_version >= kMinSchemaVersion && m.schema_version <= kSchemaVersion);
    CHECK(!m.license.empty());  // the model's, or "unspecified" before schema 3
    CHECK(p.modes() == m.top_k && p.modes() >= 1);
    CHECK(p.spec().t_obs == m.t_obs && p.spec().n_max == m.n_max);
}

TEST(predictions_are_ranked_distributions_over_the_model_modes) {
    const Predictor& p = shared_predictor();
    const int t_obs = p.spec().t_obs;
    const auto rows = walking_agents(12, t_obs, 1);
    for (std::size_t i = 0; i < 12; ++i) {
        const Prediction pred = p.predict(scene_of(rows, t_obs, i));
        CHECK(pred.modes == p.modes() && pred.steps == p.spec().t_pred);
        CHECK(pred.trajectories.size() == std::size_t(pred.modes) * pred.steps);
        double total = 0.0;
        for (int m = 0; m < pred.modes; ++m) {
            total += pred.probabilities[m];
            CHECK(pred.probabilities[m] >= 0.0);
            if (m > 0) CHECK(pred.probabilities[m] <= pred.probabilities[m - 1]);
        }
        CHECK_NEAR(total, 1.0, 1e-12);
        for (const Point q : pred.trajectories) CHECK(std::isfinite(q.x) && std::isfinite(q.y));
        CHECK(pred.neighbors.size() <= std::size_t(p.spec().neighbor_slots()));
        for (const std::int64_t c : pred.neighbors) CHECK(c >= 0 && c < 12 && c != std::int64_t(i));
    }
}

TEST(batch_and_chunked_runs_equal_single_runs) {
    const Predictor& p = shared_predictor();
    const Predictor chunked(model_path(), Options{1, 1, false, 3});
    const int t_obs = p.spec().t_obs;
    const auto rows = walking_agents(10, t_obs, 2);
    std::vector<Scene> scenes;
    for (std::size_t i = 0; i < 10; ++i) scenes.push_back(scene_of(rows, t_obs, i));
    std::vector<Prediction> batch(10), chunks(10);
    CallTimings timings;
    p.predict(scenes.data(), scenes.size(), batch.data(), 0, &timings);
    CHECK(timings.run_s > 0.0);
    chunked.predict(scenes.data(), scenes.size(), chunks.data());
    for (std::size_t i = 0; i < 10; ++i) {
        const Prediction single = p.predict(scenes[i]);
        for (const Prediction* other : {&batch[i], &chunks[i]}) {
            CHECK(other->mode_indices == single.mode_indices);
            CHECK(max_abs_difference(single, *other) <= 1e-4);
            for (int m = 0; m < single.modes; ++m) {
                CHECK_NEAR(other->probabilities[m], single.probabilities[m], 1e-5);
            }
        }
    }
}

TEST(predictions_move_with_the_world) {
    // The target frame removes translation and rotation, so moving the whole scene moves the
    // prediction with it (up to float32 rounding of the model inputs).
    const Predictor& p = shared_predictor();
    const int t_obs = p.spec().t_obs;
    const auto rows = walking_agents(8, t_obs, 3);
    const Point utm{512345.678, 4201234.5};
    const auto shifted = transformed(rows, 0.0, utm);
    const double angle = 1.1;
    const auto turned = transformed(rows, angle, {0, 0});
    int compared = 0;
    for (std::size_t i = 0; i < 8; ++i) {
        const Scene base = scene_of(rows, t_obs, i);
        if (!moving(base)) continue;
        const Prediction a = p.predict(base);
        const Prediction b = p.predict(scene_of(shifted, t_obs, i));
        const Prediction c = p.predict(scene_of(turned, t_obs, i));
        CHECK(a.neighbors == b.neighbors && a.neighbors == c.neighbors);
        CHECK(max_abs_difference(a, b, utm) <= 1e-3);
        Prediction back = c;
        for (Point& q : back.trajectories) q = transformed({q}, -angle, {0, 0})[0];
        CHECK(max_abs_difference(a, back) <= 1e-3);
        ++compared;
    }
    CHECK(compared >= 3);
}

TEST(neighbours_beyond_the_radius_change_nothing) {
    const Predictor& p = shared_predictor();
    const int t_obs = p.spec().t_obs;
    auto rows = walking_agents(5, t_obs, 4);
    const Prediction before = p.predict(scene_of(rows, t_obs, 0));
    const auto far = walking_agents(1, t_obs, 5, {p.spec().radius * 3 + 100.0, 0.0}, 1.0);
    rows.insert(rows.end(), far.begin(), far.end());
    const Prediction after = p.predict(scene_of(rows, t_obs, 0));
    CHECK(same(before, after));
    Scene alone = scene_of(rows, t_obs, 0);
    alone.neighbors = nullptr;
    alone.neighbor_count = 0;
    alone.self_index = -1;
    const Prediction solo = p.predict(alone);
    CHECK(solo.neighbors.empty() && solo.modes == p.modes());
}

TEST(top_k_keeps_the_most_probable_modes_renormalised) {
    const Predictor& p = shared_predictor();
    const int t_obs = p.spec().t_obs;
    const auto rows = walking_agents(4, t_obs, 6);
    const Scene scene = scene_of(rows, t_obs, 1);
    const Prediction all = p.predict(scene);
    const Prediction one = p.predict(scene, 1);
    CHECK(one.modes == 1 && one.probabilities[0] == 1.0);
    CHECK(one.mode_indices[0] == all.mode_indices[0]);
    CHECK(std::equal(one.trajectories.begin(), one.trajectories.end(), all.trajectories.begin(),
                     [](Point a, Point b) { return a.x == b.x && a.y == b.y; }));
    CHECK_THROWS(p.predict(scene, p.modes() + 1), "top_k must be between 1 and the model's");
    CHECK_THROWS(p.predict(scene, -1), "top_k must be between 1");
}

TEST(hostile_scenes_are_refused_not_crashed_on) {
    const Predictor& p = shared_predictor();
    const int t_obs = p.spec().t_obs;
    const double nan = std::numeric_limits<double>::quiet_NaN(),
                 inf = std::numeric_limits<double>::infinity();
    auto rows = walking_agents(3, t_obs, 7);
    const Scene good = scene_of(rows, t_obs, 0);

    auto bad_rows = rows;
    bad_rows[2].x = nan;
    CHECK_THROWS(p.predict(scene_of(bad_rows, t_obs, 0)),
                 "scene 0: target point 2 is not finite (nan");
    bad_rows = rows;
    bad_rows[std::size_t(t_obs) + 1].y = inf;
    CHECK_THROWS(p.predict(scene_of(bad_rows, t_obs, 0)), "neighbour 1 point 1 is not finite");

    Scene s = good;
    s.steps = std::size_t(t_obs) - 1;
    CHECK_THROWS(p.predict(s), "history has " + std::to_string(t_obs - 1) + " points");
    s = good;
    s.steps = 0;
    CHECK_THROWS(p.predict(s), "history has 0 points");
    s = good;
    s.target = nullptr;
    CHECK_THROWS(p.predict(s), "no target history");
    s = good;
    s.neighbors = nullptr;
    CHECK_THROWS(p.predict(s), "but neighbors is null");
    s = good;
    s.self_index = 3;
    CHECK_THROWS(p.predict(s), "self_index 3");
    CHECK_THROWS(p.predict(nullptr, 2, nullptr), "null scenes");
    p.predict(nullptr, 0, nullptr);  // an empty batch is no work

    // Huge but close together: absorbed by the double-precision origin, a finite prediction.
    std::vector<Point> huge = rows;
    for (Point& q : huge) q = {q.x + 1e15, q.y - 1e15};
    const Prediction far = p.predict(scene_of(huge, t_obs, 0));
    for (const Point q : far.trajectories) CHECK(std::isfinite(q.x) && std::isfinite(q.y));
    // Spread beyond float32 in the target frame: refused.
    std::vector<Point> apart = rows;
    apart[0] = {-1e300, 0};
    apart[std::size_t(t_obs) - 1] = {1e300, 0};
    CHECK_THROWS(p.predict(scene_of(apart, t_obs, 0)), "float32");
    apart[0] = {-1.7e308, 0};
    apart[std::size_t(t_obs) - 1] = {1.7e308, 0};
    CHECK_THROWS(p.predict(scene_of(apart, t_obs, 0)), "float32");
}

TEST(broken_model_files_are_refused) {
    CHECK_THROWS(Predictor("/nonexistent/model.onnx"),
                 "/nonexistent/model.onnx: no such model file");
    CHECK_THROWS(Predictor(temp_dir().string()), "no such model file");  // a folder
    const std::string empty = temp_path("empty.onnx");
    std::ofstream(empty).close();
    CHECK_THROWS(Predictor{empty}, "cannot load ONNX model");
    const std::string text = temp_path("text.onnx");
    std::ofstream(text) << "this is not a model\n";
    CHECK_THROWS(Predictor{text}, "cannot load ONNX model");
    const std::string bytes = read_bytes(model_path());
    const std::string half = temp_path("half.onnx");
    std::ofstream(half, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
    CHECK_THROWS(Predictor{half}, "cannot load ONNX model");
    CHECK_THROWS(Predictor(model_path(), Options{1, 1, false, 0}), "max_batch >= 1");
    CHECK_THROWS(Predictor(model_path(), Options{-1, 1, false, 8}), "invalid options");
}

TEST(models_with_wrong_metadata_are_refused) {
    const auto props = read_props(model_path());
    CHECK(props.count("gcf.dt") == 1);
    const auto edit = [&](const std::string& key, const std::optional<std::string>& value) {
        auto copy = props;
        if (value)
            copy[key] = *value;
        else
            copy.erase(key);
        return copy;
    };
    const Predictor same_props(with_props("same.onnx", props));
    CHECK(same_props.metadata().t_obs == shared_predictor().metadata().t_obs);
    CHECK_THROWS(Predictor(with_props("none.onnx", {})),
                 "metadata key 'gcf.dt' is missing; this is not a gcf export");
    CHECK_THROWS(Predictor(with_props("no_tobs.onnx", edit("gcf.t_obs", std::nullopt))),
                 "'gcf.t_obs' is missing");
    CHECK_THROWS(Predictor(with_props("schema.onnx", edit("gcf.schema_version", "4"))),
                 "schema.onnx: metadata schema 4 is outside the schemas this runtime reads "
                 "(1 to 3)");
    // Whatever schema the shipped model has: as schema 2 it may lack gcf.license, as 3 not.
    auto v2 = edit("gcf.schema_version", "2");
    v2.erase("gcf.license");
    CHECK(Predictor(with_props("v2.onnx", v2)).metadata().license == "unspecified");
    auto v3 = edit("gcf.schema_version", "3");
    v3["gcf.license"] = "\"research only\"";
    CHECK(Predictor(with_props("v3.onnx", v3)).metadata().license == "research only");
    v3.erase("gcf.license");
    CHECK_THROWS(Predictor(with_props("v3_no_license.onnx", v3)),
                 "v3_no_license.onnx: metadata key 'gcf.license' is missing");
    CHECK_THROWS(Predictor(with_props("no_temp.onnx", edit("gcf.temperature", std::nullopt))),
                 "'gcf.temperature' is missing");
    CHECK_THROWS(Predictor(with_props("temp.onnx", edit("gcf.temperature", "-1"))),
                 "temperature=-1.0 must be a positive finite number");
    CHECK_THROWS(Predictor(with_props("conv.onnx", edit("gcf.convention", "\"world-frame\""))),
                 "normalization convention world-frame");
    CHECK_THROWS(Predictor(with_props("eps.onnx", edit("gcf.stationary_eps", "0.1"))),
                 "stationary threshold 0.1 differs");
    CHECK_THROWS(Predictor(with_props("json.onnx", edit("gcf.radius", "thirty"))),
                 "'gcf.radius' is not JSON");
    const int t_obs = shared_predictor().spec().t_obs;
    CHECK_THROWS(Predictor(with_props("tobs.onnx", edit("gcf.t_obs", std::to_string(t_obs + 1)))),
                 "input target_obs has shape");
    const int n_max = shared_predictor().spec().n_max;
    CHECK_THROWS(Predictor(with_props("nmax.onnx", edit("gcf.n_max", std::to_string(n_max + 1)))),
                 "has shape");
}

// Issue 17, class 13: thread counts beyond the cores stall a machine; refused.
TEST(thread_counts_beyond_the_cores_are_refused) {
    CHECK_THROWS(Predictor(model_path(), Options{10000, 1, false, 8}), "cores here");
    CHECK_THROWS(Predictor(model_path(), Options{1, 10000, false, 8}), "cores here");
}

// Issue 16/17: the track pipeline in the library, block by block of Options::max_batch scenes,
// each block's scenes in step then agent order, the same numbers whatever the block size.
TEST(predict_tracks_streams_blocks_of_max_batch) {
    std::vector<double> t;
    std::vector<std::string> ids;
    std::vector<Point> xy;
    for (int a = 0; a < 6; ++a) {
        for (int i = 0; i < 60; ++i) {
            t.push_back(i * 0.1);
            ids.push_back("p" + std::to_string(a));
            xy.push_back({a * 2.0 + i * 0.1, a * 1.0 - i * 0.05});
        }
    }
    const TrackTable table = table_from_rows(t, ids, xy);
    const auto run = [&](int max_batch, std::vector<TrackBlock>& blocks) {
        const Predictor predictor(model_path(), Options{1, 1, false, max_batch});
        return predict_tracks(predictor, table, std::nullopt, 2, std::nullopt,
                              [&](const TrackBlock& block) { blocks.push_back(block); });
    };
    std::vector<TrackBlock> small, large;
    const auto skipped = run(7, small);
    run(1000, large);
    CHECK(skipped.empty() && large.size() == 1 && small.size() > 2);
    std::size_t row = 0;
    std::int64_t last_step = -1;
    for (const TrackBlock& block : small) {
        CHECK(block.predictions.size() <= 7 + table.agent_names.size());  // never splits a step
        CHECK(block.step.front() > last_step);
        for (std::size_t i = 0; i < block.predictions.size(); ++i, ++row) {
            CHECK(block.step[i] == large[0].step[row] && block.agent[i] == large[0].agent[row]);
            CHECK(block.predictions[i].modes == 2);
            CHECK_NEAR(block.predictions[i].trajectories[0].x,
                       large[0].predictions[row].trajectories[0].x, 1e-4);
        }
        last_step = block.step.back();
    }
    CHECK(row == large[0].predictions.size());
    // A step with more scenes than a block holds is split by agent (grid.step_blocks).
    std::vector<TrackBlock> sliced;
    run(4, sliced);
    row = 0;
    for (const TrackBlock& block : sliced) {
        CHECK(block.predictions.size() == 4 || block.predictions.size() == 2);  // 6 agents a step
        for (std::size_t i = 0; i < block.predictions.size(); ++i, ++row) {
            CHECK(block.step[i] == large[0].step[row] && block.agent[i] == large[0].agent[row]);
        }
    }
    CHECK(row == large[0].predictions.size());
    CHECK_THROWS(predict_tracks(shared_predictor(), table, 1e20, std::nullopt, std::nullopt,
                                [](const TrackBlock&) {}),
                 "field 'at': prediction time 1e+20 s must be a finite number within 1e+12 s");
    CHECK_THROWS(predict_tracks(shared_predictor(), table, std::nullopt, 0, std::nullopt,
                                [](const TrackBlock&) {}),
                 "top_k must be between 1");
}

// Any instant: the grid anchored there, each history resampled back from it, the scenes those of
// resample + scenes_at at step 0, t0 the instant itself.
TEST(predict_tracks_from_an_instant_off_the_grid) {
    std::vector<double> t;
    std::vector<std::string> ids;
    std::vector<Point> xy;
    for (int a = 0; a < 4; ++a) {
        for (int i = 0; i < 50; ++i) {
            t.push_back(i * 0.1);
            ids.push_back("p" + std::to_string(a));
            xy.push_back({a * 3.0 + i * 0.12, a * 1.5 + i * 0.04 * a});
        }
    }
    const TrackTable table = table_from_rows(t, ids, xy);
    const Predictor& p = shared_predictor();
    const SceneSpec& spec = p.spec();
    const double at = 4.15;  // between grid points (0.4 s apart) and between samples (0.1 s)
    std::vector<TrackBlock> blocks;
    predict_tracks(p, table, at, std::nullopt, std::nullopt,
                   [&](const TrackBlock& block) { blocks.push_back(block); });
    CHECK(blocks.size() == 1 && blocks[0].time_origin == at);
    const GridTracks grid = resample(table, spec.dt, std::nullopt, at);
    const StepScenes want = scenes_at(grid, spec, 0);
    const std::size_t n = want.segments.size();
    CHECK(n == 4 && blocks[0].predictions.size() == n);
    std::vector<Scene> scenes;
    for (std::size_t i = 0; i < n; ++i) {
        scenes.push_back({want.windows.data() + i * spec.t_obs, std::size_t(spec.t_obs),
                          want.windows.data(), n, std::ptrdiff_t(i)});
        // The newest history point is the track at the instant itself.
        CHECK_NEAR(scenes[i].target[spec.t_obs - 1].x, xy[i * 50].x + at * 1.2, 1e-9);
    }
    std::vector<Prediction> expected(n);
    p.predict(scenes.data(), n, expected.data());  // one batch, as predict_tracks runs it
    for (std::size_t i = 0; i < n && i < blocks[0].predictions.size(); ++i) {
        CHECK(blocks[0].step[i] == 0);
        CHECK(same(blocks[0].predictions[i], expected[i]));
    }
}

// Every Prediction carries its headings, path_headings of its own history and modes.
TEST(predictions_carry_headings_of_their_paths) {
    const Predictor& p = shared_predictor();
    const int t_obs = p.spec().t_obs;
    const auto rows = walking_agents(5, t_obs, 31);
    const Scene scene = scene_of(rows, t_obs, 2);
    const Prediction pred = p.predict(scene);
    CHECK(pred.source == Source::model && std::string(source_name(pred.source)) == "model");
    CHECK(pred.headings.size() == pred.trajectories.size());
    std::vector<double> want(pred.trajectories.size());
    path_headings(scene.target, t_obs, pred.trajectories.data(), pred.modes, pred.steps,
                  want.data());
    CHECK(pred.headings == want);
    const double pi = std::acos(-1.0);
    for (const double h : pred.headings) CHECK(h > -pi - 1e-12 && h <= pi + 1e-12);
}
