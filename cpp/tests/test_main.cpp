// Runs the registered cases. Usage: <test> [fixture args...]; GCF_TEST_FILTER=name runs one case.
#include <cstdlib>
#include <exception>

#include "check.hpp"

int main(int argc, char** argv) {
    using namespace gcf::test;
    for (int i = 1; i < argc; ++i) args().push_back(argv[i]);
    const char* filter = std::getenv("GCF_TEST_FILTER");
    int run = 0;
    for (const Case& c : cases()) {
        if (filter && std::string(filter) != c.name) continue;
        std::printf("[ RUN  ] %s\n", c.name);
        const int before = failures();
        try {
            c.body();
        } catch (const std::exception& err) {
            fail(__FILE__, __LINE__, std::string("uncaught exception: ") + err.what());
        }
        std::printf("[ %s ] %s\n", failures() == before ? " OK " : "FAIL", c.name);
        ++run;
    }
    std::printf("%d cases, %d failures\n", run, failures());
    return failures() == 0 && run > 0 ? 0 : 1;
}
