#include <cstdio>

#include "gcf/version.hpp"

int main() {
    std::printf("%s\n", gcf::version());
    return 0;
}
