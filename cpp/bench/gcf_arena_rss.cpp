// Memory of one arena setting: runs `--runs` predict calls of `--batch` scenes, then prints
// {"peak_rss_mb": VmHWM, "rss_after_mb": VmRSS} (what the process holds between calls).
//
//   gcf_arena_rss --model M.onnx --arena on|off|shrink [--batch 1] [--runs 20] [--agents 24]
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "gcf/error.hpp"
#include "gcf/predictor.hpp"
#include "scene_fixtures.hpp"

using namespace gcf;

namespace {

// A /proc/self/status field in MB (the kernel reports kB).
double status_mb(const std::string& field) {
    std::ifstream status("/proc/self/status");
    for (std::string line; std::getline(status, line);) {
        if (line.rfind(field + ":", 0) == 0) return std::stod(line.substr(field.size() + 1)) / 1024;
    }
    throw Error("no " + field + " in /proc/self/status");
}

}  // namespace

int main(int argc, char** argv) {
    try {
        std::string model;
        Options options;
        int batch = 1, runs = 20, agents = 24;
        for (int i = 1; i < argc; ++i) {
            const std::string a = argv[i];
            if (i + 1 >= argc) throw Error(a + " needs a value");
            const std::string value = argv[++i];
            if (a == "--model")
                model = value;
            else if (a == "--arena")
                options.arena = parse_arena(value);
            else if (a == "--batch")
                batch = std::stoi(value);
            else if (a == "--runs")
                runs = std::stoi(value);
            else if (a == "--agents")
                agents = std::stoi(value);
            else
                throw Error("unknown option " + a);
        }
        if (model.empty() || batch < 1 || runs < 1 || agents < 1) {
            throw Error("--model is required; --batch, --runs and --agents must be >= 1");
        }
        options.max_batch = batch;
        const Predictor predictor(model, options);
        const int t_obs = predictor.spec().t_obs;
        // Every agent of a world is the target of one scene: enough worlds for the batch.
        std::vector<std::vector<Point>> worlds;
        for (int w = 0; w * agents < batch; ++w) {
            worlds.push_back(test::walking_agents(agents, t_obs, 1 + w));
        }
        std::vector<Scene> scenes;
        for (int s = 0; s < batch; ++s) {
            scenes.push_back(test::scene_of(worlds[static_cast<std::size_t>(s / agents)], t_obs,
                                            static_cast<std::size_t>(s % agents)));
        }
        std::vector<Prediction> out(static_cast<std::size_t>(batch));
        for (int r = 0; r < runs; ++r) predictor.predict(scenes.data(), scenes.size(), out.data());
        std::printf("{\"peak_rss_mb\": %.1f, \"rss_after_mb\": %.1f}\n", status_mb("VmHWM"),
                    status_mb("VmRSS"));
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "gcf_arena_rss: %s\n", e.what());
        return 2;
    }
}
