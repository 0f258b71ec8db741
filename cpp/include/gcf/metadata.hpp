// Model facts carried in an ONNX file's custom metadata (mirrors gcf_rt/contract.py): one key
// "gcf.<name>" per fact, JSON scalar values. Parsing is separate from ONNX so it can be tested
// alone.
#pragma once

#include <map>
#include <string>

#include "gcf/contract.hpp"

namespace gcf {

// Schemas this runtime reads: kMinSchemaVersion..kSchemaVersion (the one it writes is the last).
// 2: agent_type and temperature; 3: license. A key added after schema 1 is optional in a model of
// an older schema and then takes its default (agent_type "unknown", temperature 1.0, license
// "unspecified"); in a model of a schema that has it, a missing key is refused.
inline constexpr int kSchemaVersion = 3;
inline constexpr int kMinSchemaVersion = 1;
inline constexpr const char* kMetadataPrefix = "gcf.";

struct ModelMetadata {
    double dt = 0.0;
    int t_obs = 0;
    int t_pred = 0;
    int k_modes = 0;
    int top_k = 0;
    int n_max = 0;
    double radius = 0.0;
    bool target_as_neighbor = false;
    std::string variant;
    std::string data;
    std::string agent_type;  // "vehicle", "pedestrian", ... or "unknown"
    std::string license;     // of the weights: "MIT", a research-only notice, ... or "unspecified"
    std::string package_version;
    std::string checkpoint_sha256;
    bool with_attention = false;
    std::string precision;         // "fp32", "int8" (dynamic) or "int8-static" (QDQ)
    double temperature = 1.0;      // applied inside the graph: softmax(score / temperature)
    std::string val_metrics_json;  // an object this runtime carries but does not interpret
    std::string convention;
    int convention_version = 0;
    double stationary_eps = 0.0;
    int schema_version = 0;

    SceneSpec spec() const;

    // Parse and check the entries; refuses missing keys (those of its schema: gcf.schema_version
    // is read first, and a model without it is taken as kSchemaVersion), values that are not
    // JSON of the right type, a schema outside kMinSchemaVersion..kSchemaVersion, a convention
    // other than kConvention v kConventionVersion, a stationary_eps other than kStationaryEps,
    // unknown variants, a temperature that is not a positive finite number and an invalid
    // scene spec. `source` names the model in messages.
    static ModelMetadata from_props(const std::map<std::string, std::string>& props,
                                    const std::string& source = "model");
};

}  // namespace gcf
