// Command line of gcf_predict: the options of `gcf-rt predict`, parsed without a library.
#pragma once

#include <optional>
#include <stdexcept>
#include <string>

#include "gcf/track_csv.hpp"

namespace gcf::cli {

struct CliOptions {
    std::string tracks;
    std::string model;
    ColumnMap columns;
    double time_unit = 1.0;       // seconds per unit of the time column
    std::optional<double> dt_in;  // seconds
    std::optional<double> at;     // time-column units
    std::optional<int> top_k;
    std::optional<std::string> out;  // .csv or .json; stdout (CSV) when absent
    bool help = false;
};

// A command line that cannot be parsed (exit code 2, like a typer usage error).
struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

CliOptions parse_cli(int argc, const char* const* argv);
const char* usage();

}  // namespace gcf::cli
