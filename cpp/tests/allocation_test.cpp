// The steady-state predict path allocates nothing of its own: with a reused batch size and
// reused Prediction objects, a predict call makes no more heap allocations than a bare ONNX
// Runtime Run on a pre-bound IoBinding of the same shapes (ORT's own per-Run bookkeeping); nor
// does a steady stream of frames through OnlinePredictor, with or without a frame budget.
// Counts global operator new, so it is not built with the sanitizers.
#include <onnxruntime_cxx_api.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <optional>
#include <string>
#include <vector>

#include "check.hpp"
#include "gcf/online.hpp"
#include "gcf/predictor.hpp"
#include "scene_fixtures.hpp"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
    ++g_allocations;
    if (void* p = std::malloc(n ? n : 1)) return p;
    throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
    std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
    std::free(p);
}

using namespace gcf;
using namespace gcf::test;

namespace {

constexpr int kCalls = 50, kRounds = 3;

// The fewest heap allocations per call over kRounds rounds of kCalls: the steady state. On a
// loaded machine onnxruntime's Run now and then allocates a little more in one round (a 10 Hz
// update once measured 768.2 against a bare Run's 766.1 with four other processes on two cores;
// rerun alone it passed), so one round can mistake that for the code under test.
template <typename Call>
double allocations_per_call(Call call) {
    for (int i = 0; i < 5; ++i) call();  // warm-up: workspaces, bindings, ORT arena
    double fewest = 0.0;
    for (int round = 0; round < kRounds; ++round) {
        const long before = g_allocations;
        for (int i = 0; i < kCalls; ++i) call();
        const double per_call = double(g_allocations - before) / kCalls;
        fewest = round == 0 ? per_call : std::min(fewest, per_call);
    }
    return fewest;
}

// Heap allocations of one bare ONNX Runtime Run on `b` scenes, pre-bound, with the Predictor's
// default session options: what ORT itself allocates per call.
double bare_run_allocations(const Predictor& predictor, std::int64_t b) {
    const SceneSpec& spec = predictor.spec();
    const std::int64_t t_obs = spec.t_obs, n_max = spec.n_max, k = predictor.modes();
    Ort::Env env(ORT_LOGGING_LEVEL_ERROR, "allocation_test");
    Ort::SessionOptions opts;
    opts.SetIntraOpNumThreads(1);
    opts.SetInterOpNumThreads(1);
    opts.AddConfigEntry("session.intra_op.allow_spinning", "0");
    opts.AddConfigEntry("session.inter_op.allow_spinning", "0");
    Ort::Session session(env, args().at(0).c_str(), opts);
    std::vector<float> target(std::size_t(b * t_obs * 2), 0.5f),
        neighbors(std::size_t(b * n_max * t_obs * 2));
    std::vector<std::uint8_t> mask(std::size_t(b * n_max), 0);
    for (std::int64_t i = 0; i < b; ++i) mask[std::size_t(i * n_max)] = 1;
    std::vector<float> traj(std::size_t(b * k * spec.t_pred * 2)), prob(std::size_t(b * k));
    std::vector<std::int64_t> modes(std::size_t(b * k));
    const auto cpu = Ort::MemoryInfo::CreateCpu(OrtArenaAllocator, OrtMemTypeDefault);
    const std::array<std::int64_t, 3> ts{b, t_obs, 2};
    const std::array<std::int64_t, 4> ns{b, n_max, t_obs, 2}, trs{b, k, spec.t_pred, 2};
    const std::array<std::int64_t, 2> ms{b, n_max}, ps{b, k};
    std::vector<Ort::Value> v;
    v.push_back(
        Ort::Value::CreateTensor<float>(cpu, target.data(), target.size(), ts.data(), ts.size()));
    v.push_back(Ort::Value::CreateTensor<float>(cpu, neighbors.data(), neighbors.size(), ns.data(),
                                                ns.size()));
    v.push_back(Ort::Value::CreateTensor(cpu, mask.data(), mask.size(), ms.data(), ms.size(),
                                         ONNX_TENSOR_ELEMENT_DATA_TYPE_BOOL));
    v.push_back(
        Ort::Value::CreateTensor<float>(cpu, traj.data(), traj.size(), trs.data(), trs.size()));
    v.push_back(
        Ort::Value::CreateTensor<float>(cpu, prob.data(), prob.size(), ps.data(), ps.size()));
    v.push_back(Ort::Value::CreateTensor<std::int64_t>(cpu, modes.data(), modes.size(), ps.data(),
                                                       ps.size()));
    Ort::IoBinding io(session);
    const char* names[] = {"target_obs",   "neighbor_obs",  "neighbor_mask",
                           "trajectories", "probabilities", "mode_indices"};
    for (int i = 0; i < 3; ++i) io.BindInput(names[i], v[std::size_t(i)]);
    for (int i = 3; i < 6; ++i) io.BindOutput(names[i], v[std::size_t(i)]);
    Ort::RunOptions run_options;
    return allocations_per_call([&] { session.Run(run_options, io); });
}

}  // namespace

TEST(predict_adds_no_allocations_to_onnxruntime_run) {
    const Predictor predictor(args().at(0));
    const int b = 9, t_obs = predictor.spec().t_obs;
    const auto rows = walking_agents(b, t_obs, 21);
    std::vector<Scene> scenes;
    for (std::size_t i = 0; i < std::size_t(b); ++i) scenes.push_back(scene_of(rows, t_obs, i));
    std::vector<Prediction> out(scenes.size());
    const double ours =
        allocations_per_call([&] { predictor.predict(scenes.data(), scenes.size(), out.data()); });
    const double bare = bare_run_allocations(predictor, b);
    std::printf("  heap allocations per call: predict %.2f, bare Run %.2f\n", ours, bare);
    CHECK(ours <= bare);
}

// Nine agents walking at 10 Hz, every frame answered once their histories are full: an update
// (frame checks, samples, windows, neighbours, the model's predict call, and with a cap the
// constant-velocity rest) allocates no more than the bare Run of its one model batch.
TEST(online_frames_add_no_allocations_to_onnxruntime_run) {
    const Predictor predictor(args().at(0));
    const std::size_t agents = 9;
    std::vector<std::string> ids;
    for (std::size_t a = 0; a < agents; ++a) ids.push_back("agent" + std::to_string(a));
    for (const std::optional<int> cap : {std::optional<int>(), std::optional<int>(4)}) {
        OnlineOptions options;
        options.max_agents = cap;
        OnlinePredictor online(predictor, options);
        std::vector<Point> xy(agents);
        int frame = 0;
        const auto next_frame = [&] {
            const double t = 0.1 * frame++;
            for (std::size_t a = 0; a < agents; ++a) {
                xy[a] = {3.0 * double(a) + 1.2 * t, 0.5 * double(a) - 0.4 * t};
            }
            const std::size_t answered = online.update(t, ids, xy, Point{0.0, 0.0}).size();
            CHECK(frame < 60 || answered == agents);
        };
        for (int i = 0; i < 60; ++i) next_frame();  // full histories, buffers at their size
        const double ours = allocations_per_call(next_frame);
        const double bare = bare_run_allocations(predictor, cap.value_or(int(agents)));
        std::printf("  heap allocations per frame (cap %d): update %.2f, bare Run %.2f\n",
                    cap.value_or(-1), ours, bare);
        CHECK(ours <= bare);
    }
}
