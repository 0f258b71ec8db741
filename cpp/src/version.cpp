#include "gcf/version.hpp"

namespace gcf {

// Compiled into the library: the version of the headers the library was built with.
const char* version() noexcept {
    return GCF_VERSION_STRING;
}

}  // namespace gcf
