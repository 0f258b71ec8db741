// Track files (CSV, TSV or whitespace-separated) into a validated TrackTable, mirroring
// gcf_rt.track_csv.read_tracks_csv, messages included.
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

    // The columns of a file without a header: t, id, x, y in that order.
    static ColumnMap positions() { return {"0", "1", "2", "3"}; }
};

// The command-line option that names each ColumnMap field, in both CLIs
// (track_csv.COLUMN_OPTIONS): time, agent, x, y.
inline constexpr const char* kColumnOptions[4] = {"--time-col", "--id-col", "--x-col", "--y-col"};

// The delimiters a user names (text_rows.DELIMITERS), by name or as the character itself, ' '
// meaning runs of whitespace: "comma", "semicolon", "tab", "whitespace". Anything else throws
// gcf::Error with field "delimiter".
char parse_delimiter(const std::string& value);

// time_unit is seconds per unit of the time column (0.1 for 10 Hz frame numbers). Without a
// header, columns name the fields by position ("0", "1", ...). delimiter: ',', ';', '\t' or ' '
// (any whitespace); nullopt sniffs it from the first non-blank line (';' where it has one, else
// ',', else tab, else whitespace). A missing column is refused naming every missing one and, with
// a header, the option that would pick the closest name the file has. Throws gcf::Error naming
// file:line and field.
TrackTable read_tracks_csv(const std::string& path, const ColumnMap& columns = {},
                           double time_unit = 1.0, bool header = true,
                           std::optional<char> delimiter = std::nullopt);

}  // namespace gcf
