#include "workspace.hpp"

#include <array>

namespace gcf::detail {

Workspace::Workspace(ModelSession& model) : model_(model) {
    if (model.shrink_arena) {
        run_options.AddConfigEntry("memory.enable_memory_arena_shrinkage", "cpu:0");
    }
}

void Workspace::reserve(std::size_t batch) {
    if (batch <= capacity_) return;
    const SceneSpec& spec = model_.spec;
    target_stride_ = static_cast<std::size_t>(spec.t_obs) * 2;
    neighbors_stride_ = static_cast<std::size_t>(spec.n_max) * target_stride_;
    mask_stride_ = static_cast<std::size_t>(spec.n_max);
    modes_ = static_cast<std::size_t>(model_.output_modes);
    trajectories_stride_ = modes_ * static_cast<std::size_t>(spec.t_pred) * 2;
    bound_.clear();  // their tensors point into the buffers about to move
    target_.resize(batch * target_stride_);
    neighbors_.resize(batch * neighbors_stride_);
    mask_.resize(batch * mask_stride_);
    trajectories_.resize(batch * trajectories_stride_);
    probabilities_.resize(batch * modes_);
    mode_indices_.resize(batch * modes_);
    frames.resize(batch);
    chosen.resize(batch);
    dropped.resize(batch);
    capacity_ = batch;
}

Ort::IoBinding& Workspace::binding(std::size_t batch) {
    auto& slot = bound_[batch];
    if (slot) return slot->binding;
    const SceneSpec& spec = model_.spec;
    const auto b = static_cast<std::int64_t>(batch);
    const std::int64_t t_obs = spec.t_obs, n_max = spec.n_max, k = model_.output_modes;
    const std::array<std::int64_t, 3> target_shape{b, t_obs, 2};
    const std::array<std::int64_t, 4> neighbor_shape{b, n_max, t_obs, 2};
    const std::array<std::int64_t, 2> mask_shape{b, n_max};
    const std::array<std::int64_t, 4> traj_shape{b, k, spec.t_pred, 2};
    const std::array<std::int64_t, 2> mode_shape{b, k};
    const OrtMemoryInfo* cpu = model_.cpu_memory;
    auto bound = std::make_unique<Bound>(Bound{Ort::IoBinding(model_.session), {}});
    auto& v = bound->values;
    v.push_back(Ort::Value::CreateTensor<float>(cpu, target_.data(), batch * target_stride_,
                                                target_shape.data(), target_shape.size()));
    v.push_back(Ort::Value::CreateTensor<float>(cpu, neighbors_.data(), batch * neighbors_stride_,
                                                neighbor_shape.data(), neighbor_shape.size()));
    v.push_back(Ort::Value::CreateTensor(cpu, mask_.data(), batch * mask_stride_, mask_shape.data(),
                                         mask_shape.size(), ONNX_TENSOR_ELEMENT_DATA_TYPE_BOOL));
    v.push_back(Ort::Value::CreateTensor<float>(cpu, trajectories_.data(),
                                                batch * trajectories_stride_, traj_shape.data(),
                                                traj_shape.size()));
    v.push_back(Ort::Value::CreateTensor<float>(cpu, probabilities_.data(), batch * modes_,
                                                mode_shape.data(), mode_shape.size()));
    v.push_back(Ort::Value::CreateTensor<std::int64_t>(cpu, mode_indices_.data(), batch * modes_,
                                                       mode_shape.data(), mode_shape.size()));
    Ort::IoBinding& io = bound->binding;
    io.BindInput(kTargetObs, v[0]);
    io.BindInput(kNeighborObs, v[1]);
    io.BindInput(kNeighborMask, v[2]);
    io.BindOutput(kTrajectories, v[3]);
    io.BindOutput(kProbabilities, v[4]);
    io.BindOutput(kModeIndices, v[5]);
    slot = std::move(bound);
    return slot->binding;
}

WorkspacePool::Lease WorkspacePool::acquire() {
    {
        const std::lock_guard<std::mutex> lock(mutex_);
        if (!free_.empty()) {
            std::unique_ptr<Workspace> ws = std::move(free_.back());
            free_.pop_back();
            return Lease(*this, std::move(ws));
        }
        // Room for every workspace in existence, so that give_back never allocates (it runs in
        // a destructor).
        free_.reserve(++created_);
    }
    return Lease(*this, std::make_unique<Workspace>(model_));
}

void WorkspacePool::give_back(std::unique_ptr<Workspace> ws) {
    if (!ws) return;
    const std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(std::move(ws));
}

}  // namespace gcf::detail
