#include "gcf/track_csv.hpp"

#include <locale.h>  // newlocale
#include <stdlib.h>  // strtod_l (glibc and the BSDs; g++ defines _GNU_SOURCE)

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <deque>
#include <iterator>
#include <map>
#include <new>
#include <unordered_map>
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

// The whitespace both runtimes strip (text_rows.SPACE); everything else is data.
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

// Length of the valid UTF-8 sequence at text[i] (strict, as Python's decoder: no overlong
// forms, no surrogates, nothing above U+10FFFF), or 0.
std::size_t utf8_sequence(std::string_view text, std::size_t i) {
    const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(text[i + k]); };
    const unsigned c = byte(0);
    if (c < 0x80) return 1;
    std::size_t len = 0;
    unsigned lo = 0x80, hi = 0xBF;  // allowed range of the second byte
    if (c >= 0xC2 && c <= 0xDF) {
        len = 2;
    } else if (c >= 0xE0 && c <= 0xEF) {
        len = 3;
        if (c == 0xE0) lo = 0xA0;
        if (c == 0xED) hi = 0x9F;
    } else if (c >= 0xF0 && c <= 0xF4) {
        len = 4;
        if (c == 0xF0) lo = 0x90;
        if (c == 0xF4) hi = 0x8F;
    } else {
        return 0;
    }
    if (i + len > text.size() || byte(1) < lo || byte(1) > hi) return 0;
    for (std::size_t k = 2; k < len; ++k) {
        if ((byte(k) >> 6) != 0x2) return 0;
    }
    return len;
}

// A lower bound on the bytes of a typical row ("0.1,a,1.5,2.5\n"), to reserve the columns.
constexpr std::size_t kMinRowBytes = 16;

// The file's lines, without terminators: they end at \n, \r\n or \r only (text_rows._lines).
class LineReader {
public:
    explicit LineReader(const std::string& path) : path_(path) {
        std::error_code ec;
        if (!std::filesystem::exists(path, ec)) throw Error("no such file", path);
        if (std::filesystem::is_directory(path, ec)) throw Error("cannot read: is a directory", path);
        in_.open(path, std::ios::binary);
        if (!in_) throw Error("cannot read: " + std::string(std::strerror(errno)), path);
        const auto size = std::filesystem::file_size(path, ec);
        size_ = ec ? 0 : static_cast<std::size_t>(size);  // a pipe: unknown
    }

    std::size_t size_bytes() const { return size_; }

    // The next line and its number; false at the end of the file.
    bool next(std::string& line, long long& number) {
        while (pending_.empty()) {
            if (!std::getline(in_, raw_)) {
                if (in_.bad()) throw Error("cannot read: " + std::string(std::strerror(errno)), path_);
                return false;
            }
            const bool ends_line = !in_.eof();
            if (first_ && raw_.compare(0, 3, "\xEF\xBB\xBF") == 0) raw_.erase(0, 3);  // utf-8-sig
            first_ = false;
            check_utf8(ends_line);
            split(ends_line);
        }
        line = std::move(pending_.front());
        pending_.pop_front();
        number = ++number_;
        return true;
    }

private:
    void check_utf8(bool ends_line) {
        for (std::size_t i = 0; i < raw_.size();) {
            const std::size_t len = utf8_sequence(raw_, i);
            if (len == 0) {
                throw Error("cannot read: not UTF-8 text (byte " + std::to_string(offset_ + i) + ")",
                            path_);
            }
            i += len;
        }
        offset_ += raw_.size() + (ends_line ? 1 : 0);
    }

    void split(bool ends_line) {
        std::string_view text = raw_;
        if (ends_line && !text.empty() && text.back() == '\r') text.remove_suffix(1);  // \r\n
        std::size_t from = 0;
        for (std::size_t r = text.find('\r'); r != std::string_view::npos;
             r = text.find('\r', from)) {
            pending_.emplace_back(text.substr(from, r - from));
            from = r + 1;
        }
        // After a final "\r" that ends the file, nothing follows: no empty last line.
        if (ends_line || from < text.size()) pending_.emplace_back(text.substr(from));
    }

    std::string path_;
    std::ifstream in_;
    std::string raw_;
    std::deque<std::string> pending_;
    long long number_ = 0;
    std::size_t offset_ = 0;
    std::size_t size_ = 0;
    bool first_ = true;
};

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

// The cells of one line, or nothing for a blank one.
std::vector<std::string> split_row(const std::string& line, char delimiter) {
    auto cells = delimiter == ' ' ? split_whitespace(line) : split_delimited(line, delimiter);
    const bool any = std::any_of(cells.begin(), cells.end(),
                                 [](const std::string& c) { return !is_blank(c); });
    if (!any) cells.clear();
    return cells;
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

// A number cell: not a number, or not finite, are refused naming the row.
double number_cell(const Row& row, std::size_t column, const std::string& source,
                   const std::string& field) {
    const auto value = parse_float(row.cells[column]);
    if (!value) {
        throw Error("not a number (" + detail::py_repr(strip(row.cells[column])) + ")", source,
                    row.line, field);
    }
    if (!std::isfinite(*value)) {
        throw Error("not a finite number (" + strip(row.cells[column]) + ")", source, row.line,
                    field);
    }
    return *value;
}

// ---- Missing columns: the hint of track_csv._require_columns ------------------------------------

// The names trackers and data sets commonly give each column (track_csv.COLUMN_SYNONYMS).
const std::vector<std::string> kColumnSynonyms[4] = {
    {"t", "time", "timestamp", "stamp", "frame", "frame_id"},
    {"agent_id", "id", "agent", "track_id", "object_id", "ped_id", "vehicle_id"},
    {"x", "pos_x", "position_x", "x_m"},
    {"y", "pos_y", "position_y", "y_m"}};

// str.lower() for the ASCII letters (other letters are kept as they are; see cpp/README.md).
std::string ascii_lower(std::string text) {
    for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return text;
}

// The code points of validated UTF-8 text: Python's str, which difflib compares by element.
std::u32string code_points(std::string_view text) {
    std::u32string out;
    for (std::size_t i = 0; i < text.size();) {
        const auto lead = static_cast<unsigned char>(text[i]);
        const std::size_t len = lead < 0x80 ? 1 : lead >= 0xF0 ? 4 : lead >= 0xE0 ? 3 : 2;
        char32_t code = len == 1 ? lead : lead & (0x7F >> len);
        for (std::size_t k = 1; k < len && i + k < text.size(); ++k)
            code = (code << 6) | (static_cast<unsigned char>(text[i + k]) & 0x3F);
        out.push_back(code);
        i += len;
    }
    return out;
}

// difflib.SequenceMatcher(None, a, b).ratio(): 2 M / (len(a) + len(b)), M the elements of the
// matching blocks found by recursing on the longest match (b's popular elements are no anchors
// when b has 200 or more, autojunk).
class SequenceRatio {
public:
    explicit SequenceRatio(std::u32string b) : b_(std::move(b)) {
        for (std::size_t j = 0; j < b_.size(); ++j) b2j_[b_[j]].push_back(j);
        if (b_.size() >= 200) {
            const std::size_t most = b_.size() / 100 + 1;
            for (auto it = b2j_.begin(); it != b2j_.end();)
                it = it->second.size() > most ? b2j_.erase(it) : std::next(it);
        }
    }

    double ratio(const std::u32string& a) const {
        const std::size_t length = a.size() + b_.size();
        return length ? 2.0 * static_cast<double>(matches(a)) / static_cast<double>(length) : 1.0;
    }

private:
    struct Match {
        std::size_t i, j, size;
    };

    std::size_t matches(const std::u32string& a) const {  // get_matching_blocks, summed
        std::vector<std::array<std::size_t, 4>> queue{{0, a.size(), 0, b_.size()}};
        std::size_t total = 0;
        while (!queue.empty()) {
            const auto [alo, ahi, blo, bhi] = queue.back();
            queue.pop_back();
            const Match m = longest(a, alo, ahi, blo, bhi);
            if (m.size == 0) continue;
            total += m.size;
            if (alo < m.i && blo < m.j) queue.push_back({alo, m.i, blo, m.j});
            if (m.i + m.size < ahi && m.j + m.size < bhi)
                queue.push_back({m.i + m.size, ahi, m.j + m.size, bhi});
        }
        return total;
    }

    // find_longest_match: the longest block of a[alo, ahi) equal to one of b[blo, bhi), the
    // earliest in a, then in b; then widened over equal neighbours (popular elements too).
    Match longest(const std::u32string& a, std::size_t alo, std::size_t ahi, std::size_t blo,
                  std::size_t bhi) const {
        Match best{alo, blo, 0};
        std::vector<std::size_t> run(b_.size() + 1, 0), next(b_.size() + 1, 0);  // [j + 1]
        for (std::size_t i = alo; i < ahi; ++i) {
            std::fill(next.begin(), next.end(), 0);
            const auto found = b2j_.find(a[i]);
            if (found != b2j_.end()) {
                for (const std::size_t j : found->second) {
                    if (j < blo) continue;
                    if (j >= bhi) break;
                    const std::size_t k = next[j + 1] = run[j] + 1;
                    if (k > best.size) best = {i + 1 - k, j + 1 - k, k};
                }
            }
            std::swap(run, next);
        }
        while (best.i > alo && best.j > blo && a[best.i - 1] == b_[best.j - 1]) {
            --best.i;
            --best.j;
            ++best.size;
        }
        while (best.i + best.size < ahi && best.j + best.size < bhi &&
               a[best.i + best.size] == b_[best.j + best.size]) {
            ++best.size;
        }
        return best;
    }

    std::u32string b_;
    std::map<char32_t, std::vector<std::size_t>> b2j_;
};

// difflib.get_close_matches(word, names, n=1, cutoff=0.6): the name of the highest ratio of at
// least 0.6, of equals the greatest name.
std::optional<std::string> close_match(const std::string& word,
                                       const std::vector<std::string>& names) {
    const SequenceRatio matcher(code_points(word));
    std::optional<std::pair<double, std::u32string>> best;
    std::optional<std::string> name;
    for (const std::string& candidate : names) {
        std::pair<double, std::u32string> scored{0.0, code_points(candidate)};
        scored.first = matcher.ratio(scored.second);
        if (scored.first >= 0.6 && (!best || scored > *best)) {
            best = std::move(scored);
            name = candidate;
        }
    }
    return name;
}

// _closest_name: the file's column most likely meant for `field`: the same name in other case,
// then a usual name of that column, then the shortest name containing it, then a close spelling.
std::optional<std::string> closest_name(const std::string& field,
                                        const std::vector<std::string>& synonyms,
                                        const std::vector<std::string>& names) {
    std::vector<std::string> wanted{ascii_lower(field)};
    wanted.insert(wanted.end(), synonyms.begin(), synonyms.end());
    for (const std::string& w : wanted) {
        for (const std::string& name : names) {  // the first of equals wins
            if (ascii_lower(name) == w) return name;
        }
    }
    std::optional<std::string> shortest;
    std::size_t shortest_length = 0;
    for (const std::string& name : names) {
        const std::size_t length = code_points(name).size();
        const bool contains = ascii_lower(name).find(wanted[0]) != std::string::npos;
        if (contains && (!shortest || length < shortest_length)) {
            shortest = name;
            shortest_length = length;
        }
    }
    return shortest ? shortest : close_match(field, names);
}

// _require_columns: refuse a file without every column of `columns`, naming all that are
// missing, what the file has, and (with a header) the option that would pick the closest name it
// has for each.
void require_columns(const ColumnMap& columns, const std::vector<std::string>& names,
                     const std::string& source, std::optional<long long> header_line) {
    const std::string fields[4] = {columns.time, columns.agent, columns.x, columns.y};
    const auto named = [&](const std::string& name) {
        return std::find(names.begin(), names.end(), name) != names.end();
    };
    std::vector<std::string> unused;
    for (const std::string& name : names) {
        if (std::find(std::begin(fields), std::end(fields), name) == std::end(fields))
            unused.push_back(name);
    }
    std::vector<std::size_t> missing;
    std::string listed, hints;
    for (std::size_t f = 0; f < 4; ++f) {
        if (named(fields[f])) continue;
        missing.push_back(f);
        listed += (listed.empty() ? "" : ", ") + detail::py_repr(fields[f]);
        if (const auto close = closest_name(fields[f], kColumnSynonyms[f], unused)) {
            hints += (hints.empty() ? "" : ", ") + std::string(kColumnOptions[f]) + " " + *close;
        }
    }
    if (missing.empty()) return;
    const std::string hint = header_line && !hints.empty() ? "; did you mean " + hints + "?" : "";
    throw Error(std::string("missing column") + (missing.size() > 1 ? "s " : " ") + listed +
                    " (have " + detail::py_repr(names) + hint + ")",
                source, header_line, fields[missing.front()]);
}

// Rows to compact columns, ids interned as they come (text_rows/_ChunkParser): the first bad
// row in file order is refused; within a row: field count, time, x, y, agent id.
class RowParser {
public:
    RowParser(const ColumnMap& columns, const std::vector<std::string>& names,
              std::optional<long long> header_line, double time_unit, std::string source)
        : columns_(columns), width_(names.size()), time_unit_(time_unit),
          source_(std::move(source)) {
        require_columns(columns, names, source_, header_line);
        const auto column_of = [&](const std::string& field) {
            return static_cast<std::size_t>(std::find(names.begin(), names.end(), field) -
                                            names.begin());
        };
        time_ = column_of(columns.time);
        agent_ = column_of(columns.agent);
        x_ = column_of(columns.x);
        y_ = column_of(columns.y);
    }

    // Room for `rows` rows at once: pages never written cost no memory, and the columns are not
    // copied as they grow.
    void reserve(std::size_t rows) {
        try {
            table_.time.reserve(rows);
            table_.agent.reserve(rows);
            table_.xy.reserve(rows);
            table_.line.reserve(rows);
        } catch (const std::bad_alloc&) {  // only an optimisation: grow as needed instead
        }
    }

    void add(const Row& row) {
        if (row.cells.size() != width_) {
            throw Error("expected " + std::to_string(width_) + " fields, found " +
                            std::to_string(row.cells.size()),
                        source_, row.line);
        }
        const double seconds = number_cell(row, time_, source_, columns_.time) * time_unit_;
        if (const auto problem = time_problem(seconds)) {
            throw Error(*problem, source_, row.line, columns_.time);
        }
        const double x = number_cell(row, x_, source_, columns_.x);
        const double y = number_cell(row, y_, source_, columns_.y);
        std::string id = strip(row.cells[agent_]);
        if (id.empty()) throw Error("empty agent id", source_, row.line, columns_.agent);
        const auto [it, added] = codes_.try_emplace(std::move(id), names_.size());
        if (added) names_.push_back(&it->first);
        table_.time.push_back(seconds);
        table_.agent.push_back(it->second);
        table_.xy.push_back({x, y});
        table_.line.push_back(row.line);
    }

    TrackTable table() && {
        std::vector<std::string> names;
        for (const std::string* name : names_) names.push_back(*name);
        table_.source = source_;
        try {
            return table_from_codes(std::move(table_), std::move(names));
        } catch (const Error& err) {  // the internal field name, as the file names it
            const auto field = err.field() == "time" ? columns_.time : err.field();
            throw Error(err.reason(), err.path(), err.line(), field);
        }
    }

private:
    ColumnMap columns_;
    std::size_t width_, time_ = 0, agent_ = 0, x_ = 0, y_ = 0;
    double time_unit_;
    std::string source_;
    std::unordered_map<std::string, std::int64_t> codes_;
    std::vector<const std::string*> names_;  // first-seen order; keys of codes_ (stable)
    TrackTable table_;
};

// text_rows.sniff_delimiter: ';' where the first line has one (a semicolon file's numbers may
// hold decimal commas), else ',', else tab, else whitespace.
char sniff_delimiter(const std::string& head) {
    for (const char delimiter : {';', ',', '\t'}) {
        if (head.find(delimiter) != std::string::npos) return delimiter;
    }
    return ' ';
}

}  // namespace

char parse_delimiter(const std::string& value) {
    static const std::pair<const char*, char> kDelimiters[] = {
        {"comma", ','}, {"semicolon", ';'}, {"tab", '\t'}, {"whitespace", ' '}};
    const std::string lowered = ascii_lower(value);
    for (const auto& [name, delimiter] : kDelimiters) {
        if (lowered == name || value == std::string(1, delimiter)) return delimiter;
    }
    throw Error("unknown delimiter " + detail::py_repr(value) +
                    "; use one of comma, semicolon, tab, whitespace",
                std::nullopt, std::nullopt, "delimiter");
}

TrackTable read_tracks_csv(const std::string& path, const ColumnMap& columns, double time_unit,
                           bool header, std::optional<char> delimiter) {
    if (!(time_unit > 0 && std::isfinite(time_unit))) {
        throw Error("time unit must be a positive number of seconds, got " +
                    detail::py_str(time_unit));
    }
    LineReader lines(path);
    std::string text;
    long long number = 0;
    // The next non-blank row, or nullopt at the end; the delimiter is sniffed from the first.
    const auto next_row = [&]() -> std::optional<Row> {
        while (lines.next(text, number)) {
            if (!delimiter) {
                if (is_blank(text)) continue;
                delimiter = sniff_delimiter(text);
            }
            auto cells = split_row(text, *delimiter);
            if (!cells.empty()) return Row{number, std::move(cells)};
        }
        return std::nullopt;
    };
    std::vector<std::string> names;
    std::vector<Row> held;  // without a header, every row (the widest sets the width)
    if (header) {
        const auto first = next_row();
        if (!first) throw Error("empty file, expected a header row", path, 1);
        for (const auto& name : first->cells) names.push_back(strip(name));
    } else {
        std::size_t width = 0;
        while (auto row = next_row()) {
            width = std::max(width, row->cells.size());
            held.push_back(std::move(*row));
        }
        for (std::size_t i = 0; i < width; ++i) names.push_back(std::to_string(i));
    }
    RowParser parser(columns, names, header ? std::optional<long long>(1) : std::nullopt,
                     time_unit, path);
    parser.reserve(lines.size_bytes() / kMinRowBytes);
    for (const Row& row : held) parser.add(row);
    while (auto row = next_row()) parser.add(*row);
    return std::move(parser).table();
}

}  // namespace gcf
