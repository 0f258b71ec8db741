// One Predictor shared by 4 threads, many calls each (single scenes and batches): every result is
// identical, bit for bit, to the single-threaded result of the same call.
#include <atomic>
#include <thread>
#include <vector>

#include "check.hpp"
#include "gcf/predictor.hpp"
#include "scene_fixtures.hpp"

using namespace gcf;
using namespace gcf::test;

TEST(four_threads_share_one_predictor) {
    const Predictor predictor(args().at(0));
    const int t_obs = predictor.spec().t_obs;
    constexpr int kWorlds = 6, kAgents = 9, kThreads = 4, kRounds = 8;
    std::vector<std::vector<Point>> worlds;
    for (int w = 0; w < kWorlds; ++w) worlds.push_back(walking_agents(kAgents, t_obs, 100 + w));

    // Call c of any thread: world c % kWorlds, either one scene or the whole world as a batch.
    const auto call = [&](int c, std::vector<Prediction>& out) {
        const auto& rows = worlds[static_cast<std::size_t>(c % kWorlds)];
        std::vector<Scene> scenes;
        for (std::size_t i = 0; i < kAgents; ++i) scenes.push_back(scene_of(rows, t_obs, i));
        if (c % 2) {
            out.resize(kAgents);
            predictor.predict(scenes.data(), scenes.size(), out.data());
        } else {
            out.resize(1);
            predictor.predict(scenes[static_cast<std::size_t>(c % kAgents)], out[0]);
        }
    };
    const int kCalls = 2 * kWorlds * 2;  // every (world, form) pair, twice
    std::vector<std::vector<Prediction>> expected(kCalls);
    for (int c = 0; c < kCalls; ++c) call(c, expected[static_cast<std::size_t>(c)]);

    std::atomic<int> mismatches{0}, errors{0}, done{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
        threads.emplace_back([&, t] {
            std::vector<Prediction> out;  // reused: the steady-state path
            for (int r = 0; r < kRounds; ++r) {
                for (int c = t % kCalls; c < kCalls + t % kCalls; ++c) {
                    const int which = c % kCalls;
                    try {
                        call(which, out);
                        const auto& want = expected[static_cast<std::size_t>(which)];
                        for (std::size_t i = 0; i < want.size(); ++i)
                            mismatches += !same(out[i], want[i]);
                        ++done;
                    } catch (const std::exception&) {
                        ++errors;
                    }
                }
            }
        });
    }
    for (auto& th : threads) th.join();
    CHECK(errors == 0);
    CHECK(mismatches == 0);
    CHECK(done == kThreads * kRounds * kCalls);
}
