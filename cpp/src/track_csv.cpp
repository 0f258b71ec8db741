#include "gcf/track_csv.hpp"

#include <locale.h>  // newlocale
#include <stdlib.h>  // strtod_l (glibc and the BSDs; g++ defines _GNU_SOURCE)

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <utility>
#include <vector>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf {
namespace {

struct Row {
    long long line;
    std::vector<std::string> cells;
};

bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

std::string strip(std::string_view s) {
    std::size_t a = 0, b = s.size();
    while (a < b && is_space(s[a])) ++a;
    while (b > a && is_space(s[b - 1])) --b;
    return std::string(s.substr(a, b - a));
}

bool is_blank(std::string_view s) {
    return std::all_of(s.begin(), s.end(), [](char c) { return is_space(c); });
}

// str.splitlines() for the ASCII line boundaries (\n, \r\n, \r, \v, \f, \x1c-\x1e).
std::vector<std::string> split_lines(const std::string& text) {
    std::vector<std::string> lines;
    std::string current;
    for (std::size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (c == '\n' || c == '\r' || c == '\v' || c == '\f' || c == '\x1c' || c == '\x1d' ||
            c == '\x1e') {
            if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
            lines.push_back(std::move(current));
            current.clear();
        } else {
            current += c;
        }
    }
    if (!current.empty()) lines.push_back(std::move(current));
    return lines;
}

// One line of Python's csv.reader (default dialect: '"' quotes, doubled to escape).
std::vector<std::string> split_delimited(const std::string& line, char delimiter) {
    std::vector<std::string> cells(1);
    bool quoted = false;
    for (std::size_t i = 0; i < line.size(); ++i) {
        const char c = line[i];
        std::string& cell = cells.back();
        if (quoted) {
            if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
                cell += '"';
                ++i;
            } else if (c == '"') {
                quoted = false;
            } else {
                cell += c;
            }
        } else if (c == '"' && cell.empty()) {
            quoted = true;
        } else if (c == delimiter) {
            cells.emplace_back();
        } else {
            cell += c;
        }
    }
    return line.empty() ? std::vector<std::string>{} : cells;
}

std::vector<std::string> split_whitespace(const std::string& line) {
    std::vector<std::string> cells;
    std::istringstream in(line);
    for (std::string cell; in >> cell;) cells.push_back(cell);
    return cells;
}

std::vector<Row> split_rows(const std::string& text, std::optional<char> delimiter) {
    const auto lines = split_lines(text);
    if (!delimiter) {
        const auto first = std::find_if(lines.begin(), lines.end(),
                                        [](const std::string& l) { return !is_blank(l); });
        const std::string head = first == lines.end() ? "" : *first;
        delimiter = head.find(',') != std::string::npos    ? ','
                    : head.find('\t') != std::string::npos ? '\t'
                                                           : ' ';
    }
    std::vector<Row> rows;
    for (std::size_t i = 0; i < lines.size(); ++i) {
        auto cells =
            *delimiter == ' ' ? split_whitespace(lines[i]) : split_delimited(lines[i], *delimiter);
        const bool any = std::any_of(cells.begin(), cells.end(),
                                     [](const std::string& c) { return !is_blank(c); });
        if (any) rows.push_back({static_cast<long long>(i + 1), std::move(cells)});
    }
    return rows;
}

// Python's float(cell): surrounding whitespace, a sign, decimal digits with single underscores
// between them, or inf/infinity/nan in any case.
std::optional<double> parse_float(const std::string& cell) {
    std::string s = strip(cell);
    for (std::size_t i = 0; i < s.size(); ++i) {
        if (s[i] != '_') continue;
        const bool between_digits = i > 0 && i + 1 < s.size() &&
                                    std::isdigit(static_cast<unsigned char>(s[i - 1])) &&
                                    std::isdigit(static_cast<unsigned char>(s[i + 1]));
        if (!between_digits) return std::nullopt;
        s.erase(i--, 1);
    }
    const std::size_t start = (!s.empty() && s[0] == '+') ? 1 : 0;
    if (s.size() == start || s[start] == '+' || (start == 1 && s[start] == '-') ||
        s.find('(') != std::string::npos) {
        return std::nullopt;  // from_chars would accept "nan(...)"; Python does not
    }
    double value = 0.0;
    const char* end = s.data() + s.size();
    const auto res = std::from_chars(s.data() + start, end, value);
    if (res.ptr != end) return std::nullopt;
    if (res.ec == std::errc::result_out_of_range) {
        // Python rounds overflow to +-inf and underflow to 0; from_chars only reports them.
        static const locale_t c_locale = newlocale(LC_ALL_MASK, "C", nullptr);
        return strtod_l(s.c_str() + start, nullptr, c_locale);
    }
    if (res.ec != std::errc()) return std::nullopt;
    return value;
}

std::vector<double> parse_floats(const std::vector<Row>& rows, std::size_t column,
                                 const std::string& source, const std::string& field) {
    std::vector<double> values;
    values.reserve(rows.size());
    for (const Row& row : rows) {
        const auto value = parse_float(row.cells[column]);
        if (!value) {
            throw Error("not a number (" + detail::py_repr(strip(row.cells[column])) + ")", source,
                        row.line, field);
        }
        values.push_back(*value);
    }
    for (std::size_t i = 0; i < rows.size(); ++i) {
        if (!std::isfinite(values[i])) {
            throw Error("not a finite number (" + strip(rows[i].cells[column]) + ")", source,
                        rows[i].line, field);
        }
    }
    return values;
}

// The position of the first byte that is not valid UTF-8, or npos.
std::size_t invalid_utf8_at(const std::string& text) {
    for (std::size_t i = 0; i < text.size();) {
        const auto c = static_cast<unsigned char>(text[i]);
        const std::size_t len = c < 0x80           ? 1
                                : (c >> 5) == 0x6  ? 2
                                : (c >> 4) == 0xE  ? 3
                                : (c >> 3) == 0x1E ? 4
                                                   : 0;
        if (len == 0 || i + len > text.size()) return i;
        for (std::size_t k = 1; k < len; ++k) {
            if ((static_cast<unsigned char>(text[i + k]) >> 6) != 0x2) return i;
        }
        i += len;
    }
    return std::string::npos;
}

std::string read_text(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) throw Error("no such file", path);
    if (std::filesystem::is_directory(path, ec)) throw Error("cannot read: is a directory", path);
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error("cannot read: " + std::string(std::strerror(errno)), path);
    std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    if (in.bad()) throw Error("cannot read: " + std::string(std::strerror(errno)), path);
    if (text.compare(0, 3, "\xEF\xBB\xBF") == 0) text.erase(0, 3);  // utf-8-sig
    const std::size_t bad = invalid_utf8_at(text);
    if (bad != std::string::npos) {
        throw Error("cannot read: not UTF-8 text (byte " + std::to_string(bad) + ")", path);
    }
    return text;
}

}  // namespace

TrackTable read_tracks_csv(const std::string& path, const ColumnMap& columns, double time_unit,
                           bool header, std::optional<char> delimiter) {
    if (!(time_unit > 0 && std::isfinite(time_unit))) {
        throw Error("time unit must be a positive number of seconds, got " +
                    detail::py_str(time_unit));
    }
    const std::string source = path;
    std::vector<Row> rows = split_rows(read_text(path), delimiter);
    std::vector<std::string> names;
    if (header) {
        if (rows.empty()) throw Error("empty file, expected a header row", source, 1);
        for (const auto& name : rows.front().cells) names.push_back(strip(name));
        rows.erase(rows.begin());
    } else {
        std::size_t width = 0;
        for (const Row& row : rows) width = std::max(width, row.cells.size());
        for (std::size_t i = 0; i < width; ++i) names.push_back(std::to_string(i));
    }
    const auto column_of = [&](const std::string& field) {
        const auto it = std::find(names.begin(), names.end(), field);
        if (it == names.end()) {
            throw Error("missing column (have " + detail::py_repr(names) + ")", source,
                        header ? std::optional<long long>(1) : std::nullopt, field);
        }
        return static_cast<std::size_t>(it - names.begin());
    };
    const std::size_t time_col = column_of(columns.time), agent_col = column_of(columns.agent),
                      x_col = column_of(columns.x), y_col = column_of(columns.y);
    for (const Row& row : rows) {
        if (row.cells.size() != names.size()) {
            throw Error("expected " + std::to_string(names.size()) + " fields, found " +
                            std::to_string(row.cells.size()),
                        source, row.line);
        }
    }
    std::vector<double> time = parse_floats(rows, time_col, source, columns.time);
    const std::vector<double> x = parse_floats(rows, x_col, source, columns.x);
    const std::vector<double> y = parse_floats(rows, y_col, source, columns.y);
    std::vector<std::string> agent;
    std::vector<std::int64_t> lines;
    agent.reserve(rows.size());
    for (const Row& row : rows) {
        agent.push_back(strip(row.cells[agent_col]));
        if (agent.back().empty()) throw Error("empty agent id", source, row.line, columns.agent);
        lines.push_back(row.line);
    }
    std::vector<Point> xy(rows.size());
    for (std::size_t i = 0; i < rows.size(); ++i) {
        time[i] *= time_unit;
        xy[i] = {x[i], y[i]};
    }
    try {
        return table_from_rows(std::move(time), agent, std::move(xy), source, std::move(lines));
    } catch (const Error& err) {
        // Re-label internal field names with the file's own column names.
        std::optional<std::string> field = err.field();
        if (field == "time")
            field = columns.time;
        else if (field == "x")
            field = columns.x;
        else if (field == "y")
            field = columns.y;
        throw Error(err.reason(), err.path(), err.line(), field);
    }
}

}  // namespace gcf
