// Small text helpers shared by error messages.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla {

// Case-insensitive Levenshtein distance.
size_t edit_distance(std::string_view a, std::string_view b);

// The closest candidate when it is a plausible typo of `word` (distance <= max(2, |word|/3)).
std::optional<std::string> closest_match(std::string_view word, const std::vector<std::string>& candidates);

// "; did you mean 'x'?" when closest_match finds one, else "".
std::string did_you_mean(std::string_view word, const std::vector<std::string>& candidates);

// "a, b, c"
std::string join(const std::vector<std::string>& items, std::string_view separator = ", ");

// A duration for progress lines: "42s", "3m07s", "1h05m"; "?" when negative or not finite.
std::string format_duration(double seconds);

}  // namespace fluxvla
