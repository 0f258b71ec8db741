// gcf_csv_compare EXPECTED ACTUAL [REL ABS]: the two CSVs have the same header and rows; cells
// that parse as numbers agree to REL relative (default 1e-5) with an ABS floor (default 1e-4),
// other cells are equal. Prints the first difference and exits 1; exits 2 on unreadable input.
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace {

std::vector<std::string> split(const std::string& line) {
    std::vector<std::string> cells;
    std::string cell;
    bool quoted = false;
    for (const char c : line) {
        if (c == '"')
            quoted = !quoted;
        else if (c == ',' && !quoted)
            cells.push_back(std::move(cell)), cell.clear();
        else
            cell += c;
    }
    cells.push_back(cell);
    return cells;
}

bool number(const std::string& s, double& value) {
    char* end = nullptr;
    value = std::strtod(s.c_str(), &end);
    return !s.empty() && end == s.c_str() + s.size();
}

std::vector<std::string> lines_of(const char* path) {
    std::ifstream in(path);
    if (!in) {
        std::cerr << "gcf_csv_compare: cannot read " << path << "\n";
        std::exit(2);
    }
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);) lines.push_back(line);
    return lines;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 3) {
        std::cerr << "usage: gcf_csv_compare EXPECTED ACTUAL [REL ABS]\n";
        return 2;
    }
    const double rel = argc > 3 ? std::atof(argv[3]) : 1e-5,
                 abs_floor = argc > 4 ? std::atof(argv[4]) : 1e-4;
    const auto want = lines_of(argv[1]), got = lines_of(argv[2]);
    if (want.size() != got.size()) {
        std::cerr << argv[2] << ": " << got.size() << " lines, expected " << want.size() << "\n";
        return 1;
    }
    double worst = 0.0;
    for (std::size_t i = 0; i < want.size(); ++i) {
        const auto a = split(want[i]), b = split(got[i]);
        if (a.size() != b.size()) {
            std::cerr << argv[2] << ":" << i + 1 << ": " << b.size() << " cells, expected "
                      << a.size() << "\n";
            return 1;
        }
        for (std::size_t c = 0; c < a.size(); ++c) {
            double x = 0, y = 0;
            const bool numeric = i > 0 && number(a[c], x) && number(b[c], y);
            const double diff = numeric ? std::fabs(x - y) : 0.0;
            if (numeric ? diff > std::fmax(abs_floor, rel * std::fmax(std::fabs(x), std::fabs(y)))
                        : a[c] != b[c]) {
                std::cerr << argv[2] << ":" << i + 1 << ": column " << c + 1 << " is '" << b[c]
                          << "', expected '" << a[c] << "'\n";
                return 1;
            }
            worst = std::fmax(worst, diff);
        }
    }
    std::cout << "same: " << want.size() << " lines, largest numeric difference " << worst << "\n";
    return 0;
}
