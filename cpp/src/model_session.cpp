#include "model_session.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <thread>
#include <map>
#include <vector>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf::detail {
namespace {

struct TensorInfo {
    ONNXTensorElementDataType type = ONNX_TENSOR_ELEMENT_DATA_TYPE_UNDEFINED;
    std::vector<std::int64_t> shape;   // -1 for a symbolic dimension
    std::vector<std::string> symbols;  // the symbolic names ("" where fixed or unnamed)
};

using IoMap = std::map<std::string, TensorInfo>;

std::string trim_ascii(std::string text) {
    const char* space = " \t\n\r\v\f";
    text.erase(0, text.find_first_not_of(space));
    text.erase(text.find_last_not_of(space) + 1);
    return text;
}

// onnxruntime's own log (severity 0 verbose .. 4 fatal) stays off stderr unless
// GCF_ORT_LOG_LEVEL asks for it (session.ORT_LOG_ENV).
OrtLoggingLevel ort_log_level() {
    const char* text = std::getenv("GCF_ORT_LOG_LEVEL");
    if (text == nullptr) return ORT_LOGGING_LEVEL_FATAL;
    const std::string value = trim_ascii(text);
    if (value.size() != 1 || value[0] < '0' || value[0] > '4') {
        throw Error("GCF_ORT_LOG_LEVEL must be one of 0..4 (onnxruntime log severity), got " +
                    py_repr(value));
    }
    return static_cast<OrtLoggingLevel>(value[0] - '0');
}

Ort::SessionOptions session_options(const Options& options, OrtLoggingLevel log_level) {
    // More threads than cores only contend (thousands can stall the machine).
    const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    if (options.intra_threads < 0 || options.inter_threads < 0 || options.max_batch < 1 ||
        options.intra_threads > cores || options.inter_threads > cores) {
        throw Error(
            "invalid options: thread counts must be 0 (ONNX Runtime's default) to the " +
            std::to_string(cores) + " cores here, and max_batch >= 1");
    }
    Ort::SessionOptions opts;
    opts.SetLogSeverityLevel(static_cast<int>(log_level));
    opts.SetIntraOpNumThreads(options.intra_threads);
    opts.SetInterOpNumThreads(options.inter_threads);
    opts.SetExecutionMode(options.inter_threads > 1 ? ORT_PARALLEL : ORT_SEQUENTIAL);
    opts.SetGraphOptimizationLevel(GraphOptimizationLevel::ORT_ENABLE_ALL);
    const char* spin = options.allow_spinning ? "1" : "0";
    opts.AddConfigEntry("session.intra_op.allow_spinning", spin);
    opts.AddConfigEntry("session.inter_op.allow_spinning", spin);
    if (options.arena == Arena::off) opts.DisableCpuMemArena();
    return opts;
}

// Names in model order, and each one's tensor type and shape.
template <typename NameAt, typename InfoAt>
std::pair<std::vector<std::string>, IoMap> read_io(std::size_t count, NameAt name_at,
                                                   InfoAt info_at) {
    Ort::AllocatorWithDefaultOptions allocator;
    std::vector<std::string> names;
    IoMap io;
    for (std::size_t i = 0; i < count; ++i) {
        const std::string name = name_at(i, allocator).get();
        names.push_back(name);
        const Ort::TypeInfo info = info_at(i);
        if (info.GetONNXType() != ONNX_TYPE_TENSOR) {
            io[name] = {};
            continue;
        }
        const auto tensor = info.GetTensorTypeAndShapeInfo();
        TensorInfo& t = io[name];
        t.type = tensor.GetElementType();
        t.shape = tensor.GetShape();
        std::vector<const char*> symbols(t.shape.size(), nullptr);
        tensor.GetSymbolicDimensions(symbols.data(), symbols.size());
        for (const char* symbol : symbols) t.symbols.emplace_back(symbol ? symbol : "");
    }
    return {names, io};
}

std::map<std::string, std::string> read_gcf_props(Ort::Session& session) {
    Ort::AllocatorWithDefaultOptions allocator;
    const Ort::ModelMetadata metadata = session.GetModelMetadata();
    std::map<std::string, std::string> props;
    for (const auto& key : metadata.GetCustomMetadataMapKeysAllocated(allocator)) {
        const std::string name = key.get();
        if (name.rfind(kMetadataPrefix, 0) != 0) continue;
        props[name] = metadata.LookupCustomMetadataMapAllocated(name.c_str(), allocator).get();
    }
    return props;
}

std::string type_text(ONNXTensorElementDataType type) {
    switch (type) {
        case ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT:
            return "float32";
        case ONNX_TENSOR_ELEMENT_DATA_TYPE_BOOL:
            return "bool";
        case ONNX_TENSOR_ELEMENT_DATA_TYPE_INT64:
            return "int64";
        case ONNX_TENSOR_ELEMENT_DATA_TYPE_UNDEFINED:
            return "non-tensor";
        default:
            return "element type " + std::to_string(type);
    }
}

// A shape as Python's onnxruntime prints it: ['batch', 8, 2] (None for an unnamed dimension).
std::string shape_text(const TensorInfo& info) {
    std::string out = "[";
    for (std::size_t d = 0; d < info.shape.size(); ++d) {
        out += d ? ", " : "";
        if (info.shape[d] >= 0)
            out += std::to_string(info.shape[d]);
        else
            out += info.symbols[d].empty() ? "None" : py_repr(info.symbols[d]);
    }
    return out + "]";
}

std::string dims_text(const std::vector<std::int64_t>& dims) {
    std::string out = "[B";
    for (const std::int64_t d : dims) out += ", " + (d < 0 ? std::string("?") : std::to_string(d));
    return out + "]";
}

// The Python runtime's checks (_check_io): exactly the contract inputs, the contract outputs
// first and in order, input shapes as the metadata implies.
void check_io_like_python(const std::vector<std::string>& input_names, const IoMap& inputs,
                          const std::vector<std::string>& output_names, const SceneSpec& spec,
                          const std::string& path) {
    const std::vector<std::string> want_in{kTargetObs, kNeighborObs, kNeighborMask};
    const std::vector<std::string> want_out{kTrajectories, kProbabilities, kModeIndices};
    std::vector<std::string> sorted_in = input_names;
    std::sort(sorted_in.begin(), sorted_in.end());
    std::vector<std::string> sorted_want = want_in;
    std::sort(sorted_want.begin(), sorted_want.end());
    const bool outputs_ok = output_names.size() >= want_out.size() &&
                            std::equal(want_out.begin(), want_out.end(), output_names.begin());
    if (sorted_in != sorted_want || !outputs_ok) {
        throw Error("model I/O " + py_repr(sorted_in) + " -> " + py_repr(output_names) +
                        " is not the gcf contract " + py_repr(want_in) + " -> " + py_repr(want_out),
                    path);
    }
    const std::map<std::string, std::vector<std::int64_t>> expected{
        {kTargetObs, {spec.t_obs, 2}},
        {kNeighborObs, {spec.n_max, spec.t_obs, 2}},
        {kNeighborMask, {spec.n_max}}};
    for (const std::string& name : want_in) {
        const TensorInfo& info = inputs.at(name);
        const std::vector<std::int64_t>& dims = expected.at(name);
        bool ok = info.shape.size() == dims.size() + 1;
        for (std::size_t d = 0; ok && d < dims.size(); ++d) {
            ok = info.shape[d + 1] < 0 || info.shape[d + 1] == dims[d];
        }
        if (!ok) {
            throw Error("input " + name + " has shape " + shape_text(info) + ", metadata implies " +
                            dims_text(dims),
                        path);
        }
    }
}

// Element type and fixed dimensions (expected -1 = any) of one contract tensor, which the
// Python runtime leaves to onnxruntime to find at the first run. Returns its shape.
std::vector<std::int64_t> require_tensor(const IoMap& io, const char* kind, const char* name,
                                         ONNXTensorElementDataType type,
                                         const std::vector<std::int64_t>& expected,
                                         const std::string& path) {
    const TensorInfo& info = io.at(name);
    bool ok = info.type == type && info.shape.size() == expected.size();
    for (std::size_t d = 0; ok && d < expected.size(); ++d) {
        ok = expected[d] < 0 || info.shape[d] < 0 || info.shape[d] == expected[d];
    }
    if (!ok) {
        std::string want = "[";
        for (std::size_t d = 0; d < expected.size(); ++d) {
            want += (d ? ", " : "") +
                    (expected[d] < 0 ? std::string("?") : std::to_string(expected[d]));
        }
        throw Error(std::string(kind) + " " + name + " is " + type_text(info.type) + " " +
                        shape_text(info) + "; the gcf contract needs " + type_text(type) + " " +
                        want + "]",
                    path);
    }
    return info.shape;
}

}  // namespace

ModelSession::ModelSession(const std::string& model_path, const Options& options)
    : path(model_path), env(nullptr), shrink_arena(options.arena == Arena::shrink) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw Error("no such model file", path);
    require_ort_api();
    const OrtLoggingLevel log_level = ort_log_level();
    const Ort::SessionOptions opts = session_options(options, log_level);
    env = Ort::Env(log_level, "gcf");
    try {
        session = Ort::Session(env, path.c_str(), opts);
    } catch (const Ort::Exception& err) {
        throw Error("cannot load ONNX model: " + first_line(err.what()), path);
    }
    metadata = ModelMetadata::from_props(read_gcf_props(session), path);
    spec = metadata.spec();

    const auto [input_names, inputs] = read_io(
        session.GetInputCount(),
        [&](std::size_t i, OrtAllocator* a) { return session.GetInputNameAllocated(i, a); },
        [&](std::size_t i) { return session.GetInputTypeInfo(i); });
    const auto [output_names, outputs] = read_io(
        session.GetOutputCount(),
        [&](std::size_t i, OrtAllocator* a) { return session.GetOutputNameAllocated(i, a); },
        [&](std::size_t i) { return session.GetOutputTypeInfo(i); });
    check_io_like_python(input_names, inputs, output_names, spec, path);

    const std::int64_t t_obs = spec.t_obs, n_max = spec.n_max, t_pred = spec.t_pred;
    const auto f32 = ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT;
    const auto target = require_tensor(inputs, "input", kTargetObs, f32, {-1, t_obs, 2}, path);
    require_tensor(inputs, "input", kNeighborObs, f32, {-1, n_max, t_obs, 2}, path);
    require_tensor(inputs, "input", kNeighborMask, ONNX_TENSOR_ELEMENT_DATA_TYPE_BOOL, {-1, n_max},
                   path);
    const auto traj =
        require_tensor(outputs, "output", kTrajectories, f32, {-1, -1, t_pred, 2}, path);
    // A symbolic mode axis is taken to hold top_k modes; onnxruntime refuses the run otherwise.
    output_modes = traj[1] > 0 ? static_cast<int>(traj[1]) : metadata.top_k;
    if (output_modes < metadata.top_k) {
        throw Error("model returns " + std::to_string(output_modes) + " modes, metadata promises " +
                        std::to_string(metadata.top_k),
                    path);
    }
    require_tensor(outputs, "output", kProbabilities, f32, {-1, output_modes}, path);
    require_tensor(outputs, "output", kModeIndices, ONNX_TENSOR_ELEMENT_DATA_TYPE_INT64,
                   {-1, output_modes}, path);
    if (target[0] > 1) {
        throw Error("model has a fixed batch of " + std::to_string(target[0]) +
                        "; export it with a dynamic batch axis",
                    path);
    }
    batch_limit = target[0] == 1 ? 1 : options.max_batch;
    cpu_memory = Ort::MemoryInfo::CreateCpu(OrtArenaAllocator, OrtMemTypeDefault);
}

}  // namespace gcf::detail
