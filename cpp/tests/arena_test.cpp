// Options::arena: every setting gives the default's predictions bit for bit, also when batch
// sizes change between calls (a shrunk arena must grow again) and over repeated calls.
#include <vector>

#include "check.hpp"
#include "gcf/predictor.hpp"
#include "scene_fixtures.hpp"

using namespace gcf;
using namespace gcf::test;

namespace {

// Predictions of the batches 9, 1, 24, 1 (agents of one world, each in turn the target).
std::vector<Prediction> run_batches(const Predictor& predictor) {
    const int t_obs = predictor.spec().t_obs;
    const std::vector<Point> rows = walking_agents(24, t_obs, 7);
    std::vector<Scene> scenes;
    for (std::size_t i = 0; i < 24; ++i) scenes.push_back(scene_of(rows, t_obs, i));
    std::vector<Prediction> all;
    for (const std::size_t batch : {9, 1, 24, 1}) {
        std::vector<Prediction> out(batch);
        predictor.predict(scenes.data(), batch, out.data());
        all.insert(all.end(), out.begin(), out.end());
    }
    return all;
}

}  // namespace

TEST(every_arena_setting_predicts_the_same) {
    const std::vector<Prediction> expected = run_batches(Predictor(args().at(0)));
    for (const Arena arena : {Arena::off, Arena::shrink}) {
        Options options;
        options.arena = arena;
        const Predictor predictor(args().at(0), options);
        for (int round = 0; round < 2; ++round) {
            const std::vector<Prediction> got = run_batches(predictor);
            CHECK(got.size() == expected.size());
            for (std::size_t i = 0; i < got.size() && i < expected.size(); ++i) {
                CHECK(same(got[i], expected[i]));
            }
        }
    }
}
