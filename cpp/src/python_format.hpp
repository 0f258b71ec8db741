// Python-style renderings used in error messages, so that the C++ and Python runtimes word their
// messages the same way (repr of a string or list, str of a float, format spec 'g').
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace gcf::detail {

std::string py_repr(std::string_view text);                  // 'abc' (or "it's")
std::string py_repr(const std::vector<std::string>& items);  // ['t', 'x']
std::string py_str(double value);                            // repr(): 0.1, 100000.0, 1e-05, nan
std::string py_g(double value);                              // f"{value:g}"
// errors.one_line: printable ASCII, other characters escaped as Python's ascii() does
// (\x0b, \xf1, \u2028, \U000e0001), so that a message is one line whatever the input held.
std::string one_line(std::string_view text);

}  // namespace gcf::detail
