// Per-caller buffers for Run: model inputs and outputs, ONNX Runtime tensors bound over them, and
// the per-scene bookkeeping between preparation and de-normalisation. A pool hands one workspace
// to each concurrent caller, so one Predictor serves many threads without locking around Run.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "gcf/contract.hpp"
#include "model_session.hpp"

namespace gcf::detail {

class Workspace {
public:
    explicit Workspace(ModelSession& model);

    // Buffers for `batch` scenes; grows only, and growing drops the bindings over old buffers.
    void reserve(std::size_t batch);
    // A binding of the contract inputs/outputs over the first `batch` scenes, made once per size.
    Ort::IoBinding& binding(std::size_t batch);

    float* target(std::size_t b) { return target_.data() + b * target_stride_; }
    float* neighbors(std::size_t b) { return neighbors_.data() + b * neighbors_stride_; }
    std::uint8_t* mask(std::size_t b) { return mask_.data() + b * mask_stride_; }
    const float* trajectories(std::size_t b) const {
        return trajectories_.data() + b * trajectories_stride_;
    }
    const float* probabilities(std::size_t b) const { return probabilities_.data() + b * modes_; }
    const std::int64_t* mode_indices(std::size_t b) const {
        return mode_indices_.data() + b * modes_;
    }

    std::vector<TargetFrame> frames;
    std::vector<std::vector<std::int64_t>> chosen;
    std::vector<std::int64_t> dropped;
    SelectionScratch selection;
    Ort::RunOptions run_options;

private:
    struct Bound {
        Ort::IoBinding binding;
        std::vector<Ort::Value> values;  // kept alive for the binding
    };

    ModelSession& model_;
    std::size_t capacity_ = 0;
    std::size_t target_stride_ = 0, neighbors_stride_ = 0, mask_stride_ = 0,
                trajectories_stride_ = 0, modes_ = 0;
    std::vector<float> target_, neighbors_;
    std::vector<std::uint8_t> mask_;  // ONNX bool tensor: one byte per element
    std::vector<float> trajectories_, probabilities_;
    std::vector<std::int64_t> mode_indices_;
    std::map<std::size_t, std::unique_ptr<Bound>> bound_;  // by batch size
};

class WorkspacePool {
public:
    explicit WorkspacePool(ModelSession& model) : model_(model) {}

    // Returns its workspace to the pool when destroyed.
    class Lease {
    public:
        Lease(WorkspacePool& pool, std::unique_ptr<Workspace> ws)
            : pool_(pool), ws_(std::move(ws)) {}
        ~Lease() { pool_.give_back(std::move(ws_)); }
        Lease(const Lease&) = delete;
        Lease& operator=(const Lease&) = delete;
        Workspace& operator*() { return *ws_; }

    private:
        WorkspacePool& pool_;
        std::unique_ptr<Workspace> ws_;
    };

    Lease acquire();

private:
    void give_back(std::unique_ptr<Workspace> ws);

    ModelSession& model_;
    std::mutex mutex_;
    std::vector<std::unique_ptr<Workspace>> free_;
    std::size_t created_ = 0;
};

}  // namespace gcf::detail
