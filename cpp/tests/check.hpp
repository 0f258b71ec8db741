// A minimal test harness: TEST cases registered at static init, CHECK macros that count
// failures, and a main that runs every case (or those named on the command line).
#pragma once

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "gcf/error.hpp"

namespace gcf::test {

struct Case {
    const char* name;
    std::function<void()> body;
};

inline std::vector<Case>& cases() {
    static std::vector<Case> all;
    return all;
}

inline int& failures() {
    static int count = 0;
    return count;
}

struct Register {
    Register(const char* name, std::function<void()> body) {
        cases().push_back({name, std::move(body)});
    }
};

inline void fail(const char* file, int line, const std::string& what) {
    std::printf("  FAILED %s:%d: %s\n", file, line, what.c_str());
    ++failures();
}

// A scratch folder for this test process, removed when it exits.
inline const std::filesystem::path& temp_dir() {
    struct Dir {
        std::filesystem::path path =
            std::filesystem::temp_directory_path() / ("gcf_test_" + std::to_string(::getpid()));
        Dir() { std::filesystem::create_directories(path); }
        ~Dir() {
            std::error_code ec;
            std::filesystem::remove_all(path, ec);
        }
    };
    static const Dir dir;
    return dir.path;
}

// Command-line arguments after the case filter, for fixtures (model path, data files).
inline std::vector<std::string>& args() {
    static std::vector<std::string> all;
    return all;
}

}  // namespace gcf::test

#define GCF_CONCAT_(a, b) a##b
#define GCF_CONCAT(a, b) GCF_CONCAT_(a, b)
#define TEST(name)                                                               \
    static void name();                                                          \
    static const ::gcf::test::Register GCF_CONCAT(register_, name)(#name, name); \
    static void name()

#define CHECK(cond)                                                             \
    do {                                                                        \
        if (!(cond)) ::gcf::test::fail(__FILE__, __LINE__, "CHECK(" #cond ")"); \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                               \
    do {                                                                                    \
        const double va_ = (a), vb_ = (b);                                                  \
        if (!(std::fabs(va_ - vb_) <= (tol))) {                                             \
            ::gcf::test::fail(__FILE__, __LINE__,                                           \
                              std::string(#a " = ") + std::to_string(va_) + ", " #b " = " + \
                                  std::to_string(vb_));                                     \
        }                                                                                   \
    } while (0)

// The statement must throw gcf::Error whose message contains `text`.
#define CHECK_THROWS(statement, text)                                                     \
    do {                                                                                  \
        try {                                                                             \
            statement;                                                                    \
            ::gcf::test::fail(__FILE__, __LINE__, "no gcf::Error from " #statement);      \
        } catch (const ::gcf::Error& err_) {                                              \
            if (std::string(err_.what()).find(text) == std::string::npos) {               \
                ::gcf::test::fail(                                                        \
                    __FILE__, __LINE__,                                                   \
                    std::string("message '") + err_.what() + "' lacks '" + (text) + "'"); \
            }                                                                             \
        } catch (const std::exception& err_) {                                            \
            ::gcf::test::fail(__FILE__, __LINE__,                                         \
                              std::string("not a gcf::Error: ") + err_.what());           \
        }                                                                                 \
    } while (0)
