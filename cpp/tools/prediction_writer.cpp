#include "prediction_writer.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>

#include "gcf/error.hpp"
#include "python_format.hpp"

namespace gcf::cli {
namespace {

// The one float format of every text output (output.format_number).
std::string format_number(double value) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.10g", value);
    return buf;
}

std::string lower_extension(const std::string& path) {
    const std::size_t slash = path.find_last_of('/');
    const std::string name = path.substr(slash == std::string::npos ? 0 : slash + 1);
    const std::size_t dot = name.find_last_of('.');
    // Path.suffix: no suffix for names like ".csv" or "file."
    if (dot == std::string::npos || dot == 0 || dot + 1 == name.size()) return "";
    std::string ext = name.substr(dot);
    for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return ext;
}

// csv.writer's QUOTE_MINIMAL.
std::string csv_field(const std::string& text) {
    if (text.find_first_of(",\"\r\n") == std::string::npos) return text;
    std::string out = "\"";
    for (const char c : text) out += c == '"' ? std::string("\"\"") : std::string(1, c);
    return out + "\"";
}

// json.dumps of a str with ensure_ascii: non-ASCII as \uXXXX (surrogate pairs above U+FFFF).
std::string json_string(const std::string& text) {
    std::string out = "\"";
    char buf[16];
    for (std::size_t i = 0; i < text.size();) {
        const auto c = static_cast<unsigned char>(text[i]);
        if (c < 0x80) {
            ++i;
            switch (c) {
                case '"':
                    out += "\\\"";
                    break;
                case '\\':
                    out += "\\\\";
                    break;
                case '\n':
                    out += "\\n";
                    break;
                case '\r':
                    out += "\\r";
                    break;
                case '\t':
                    out += "\\t";
                    break;
                case '\b':
                    out += "\\b";
                    break;
                case '\f':
                    out += "\\f";
                    break;
                default:
                    if (c < 0x20) {
                        std::snprintf(buf, sizeof buf, "\\u%04x", c);
                        out += buf;
                    } else {
                        out += static_cast<char>(c);
                    }
            }
            continue;
        }
        // The reader validated UTF-8, so the sequence length follows from the lead byte.
        const int len = c >= 0xF0 ? 4 : c >= 0xE0 ? 3 : 2;
        unsigned code = c & (0x3F >> (len - 1));
        for (int k = 1; k < len && i + k < text.size(); ++k)
            code = (code << 6) | (text[i + k] & 0x3F);
        i += len;
        if (code >= 0x10000) {
            code -= 0x10000;
            std::snprintf(buf, sizeof buf, "\\u%04x\\u%04x", 0xD800 + (code >> 10),
                          0xDC00 + (code & 0x3FF));
        } else {
            std::snprintf(buf, sizeof buf, "\\u%04x", code);
        }
        out += buf;
    }
    return out + "\"";
}

void write_csv(const std::vector<SceneOutput>& scenes, double dt, double time_unit,
               std::ostream& out) {
    out << "agent_id,t0,mode,probability,step,t,x,y\n";
    for (const SceneOutput& scene : scenes) {
        const Prediction& p = *scene.prediction;
        const double t0 = static_cast<double>(scene.step) * dt / time_unit;
        const std::string id = csv_field(*scene.agent_id), t0_text = format_number(t0);
        for (int m = 0; m < p.modes; ++m) {
            const std::string prob = format_number(p.probabilities[m]);
            const Point* traj = p.mode(m);
            for (int s = 1; s <= p.steps; ++s) {
                out << id << ',' << t0_text << ',' << m << ',' << prob << ',' << s << ','
                    << format_number(t0 + s * dt / time_unit) << ',' << format_number(traj[s - 1].x)
                    << ',' << format_number(traj[s - 1].y) << '\n';
            }
        }
    }
}

// json.dump(document, indent=1): one value per line, nested one space deeper.
void write_json(const std::vector<SceneOutput>& scenes, double dt, double time_unit,
                std::ostream& out) {
    using detail::py_str;
    const auto list = [&](const std::string& pad, const Prediction& p, int m, auto value_of) {
        out << "[\n";
        for (int s = 0; s < p.steps; ++s) {
            out << pad << ' ' << py_str(value_of(p.mode(m)[s], s))
                << (s + 1 < p.steps ? ",\n" : "\n");
        }
        out << pad << "]";
    };
    out << "{\n \"time_unit\": " << py_str(time_unit) << ",\n \"dt\": " << py_str(dt)
        << ",\n \"predictions\": [";
    for (std::size_t i = 0; i < scenes.size(); ++i) {
        const Prediction& p = *scenes[i].prediction;
        const double t0 = static_cast<double>(scenes[i].step) * dt / time_unit;
        out << (i ? ",\n" : "\n") << "  {\n   \"agent_id\": " << json_string(*scenes[i].agent_id)
            << ",\n   \"t0\": " << py_str(t0) << ",\n   \"modes\": [";
        for (int m = 0; m < p.modes; ++m) {
            out << (m ? ",\n" : "\n") << "    {\n     \"mode\": " << m
                << ",\n     \"probability\": " << py_str(p.probabilities[m])
                << ",\n     \"mode_index\": " << p.mode_indices[m] << ",\n     \"t\": ";
            list("     ", p, m, [&](Point, int s) { return t0 + (s + 1) * dt / time_unit; });
            out << ",\n     \"x\": ";
            list("     ", p, m, [](Point q, int) { return q.x; });
            out << ",\n     \"y\": ";
            list("     ", p, m, [](Point q, int) { return q.y; });
            out << "\n    }";
        }
        out << (p.modes ? "\n   ]" : "]") << "\n  }";
    }
    out << (scenes.empty() ? "]" : "\n ]") << "\n}\n";
}

}  // namespace

void check_output_path(const std::string& path) {
    const std::string ext = lower_extension(path);
    if (ext != ".csv" && ext != ".json") {
        throw Error("unknown output format; use one of .csv, .json", path);
    }
}

void write_prediction(const std::vector<SceneOutput>& scenes, double dt, double time_unit,
                      const std::optional<std::string>& path) {
    if (!path) {
        write_csv(scenes, dt, time_unit, std::cout);
        std::cout.flush();
        return;
    }
    check_output_path(*path);
    std::ofstream file(*path, std::ios::binary | std::ios::trunc);
    if (!file) throw Error("cannot write: " + std::string(std::strerror(errno)), *path);
    (lower_extension(*path) == ".json" ? write_json : write_csv)(scenes, dt, time_unit, file);
    file.close();
    if (!file) throw Error("cannot write: " + std::string(std::strerror(errno)), *path);
}

}  // namespace gcf::cli
