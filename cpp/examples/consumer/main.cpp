// Uses an installed gcf (find_package(gcf), gcf::gcf): prints the library version, predicts one
// synthetic scene (a few agents walking straight lines) and prints the top mode's final point.
// Usage: gcf_consumer MODEL.onnx
#include <cstdio>
#include <exception>
#include <vector>

#include "gcf/error.hpp"
#include "gcf/predictor.hpp"
#include "gcf/version.hpp"

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: gcf_consumer MODEL.onnx\n");
        return 64;
    }
    std::printf("gcf %s (headers %s)\n", gcf::version(), GCF_VERSION_STRING);
    try {
        const gcf::Predictor predictor(argv[1]);
        const gcf::SceneSpec& spec = predictor.spec();
        // Four agents, t_obs points each on the model's grid, oldest first: row 0 is the target,
        // every row a candidate neighbour.
        const int agents = 4;
        std::vector<gcf::Point> rows;
        for (int a = 0; a < agents; ++a) {
            const double vx = 1.0 + 0.25 * a, vy = 0.1 * a;  // metres per second
            for (int s = 0; s < spec.t_obs; ++s) {
                const double t = s * spec.dt;
                rows.push_back({-5.0 + 3.0 * a + vx * t, 2.0 * a + vy * t});
            }
        }
        const gcf::Scene scene{rows.data(), static_cast<std::size_t>(spec.t_obs), rows.data(),
                               static_cast<std::size_t>(agents), /*self_index=*/0};
        const gcf::Prediction prediction = predictor.predict(scene);
        const gcf::Point last = prediction.mode(0)[prediction.steps - 1];
        std::printf("top mode (p=%.3f) ends after %g s at x=%.3f y=%.3f\n",
                    prediction.probabilities[0], prediction.steps * spec.dt, last.x, last.y);
        return 0;
    } catch (const gcf::Error& err) {
        std::fprintf(stderr, "gcf_consumer: error: %s\n", err.what());
        return 2;
    } catch (const std::exception& err) {
        std::fprintf(stderr, "gcf_consumer: internal error: %s\n", err.what());
        return 1;
    }
}
