// Track files (CSV, TSV or whitespace-separated) into a validated TrackTable, mirroring
// gcf_rt.tracks.read_tracks_csv, messages included.
#pragma once

#include <optional>
#include <string>

#include "gcf/contract.hpp"

namespace gcf {

// Names of the four columns a track file must have.
struct ColumnMap {
    std::string time = "t";
    std::string agent = "agent_id";
    std::string x = "x";
    std::string y = "y";
};

// time_unit is seconds per unit of the time column (0.1 for 10 Hz frame numbers). Without a
// header, columns name the fields by position ("0", "1", ...). delimiter: ',', '\t' or ' ' (any
// whitespace); nullopt sniffs it from the first non-blank line. Throws gcf::Error naming
// file:line and field.
TrackTable read_tracks_csv(const std::string& path, const ColumnMap& columns = {},
                           double time_unit = 1.0, bool header = true,
                           std::optional<char> delimiter = std::nullopt);

}  // namespace gcf
