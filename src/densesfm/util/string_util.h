#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace densesfm {

std::string_view Trim(std::string_view text);
// Splits on runs of blanks (spaces/tabs); never returns empty tokens.
std::vector<std::string> SplitWhitespace(std::string_view text);
std::vector<std::string> Split(std::string_view text, char separator);
// True if any character is a blank (space, tab, newline, ...).
bool ContainsWhitespace(std::string_view text);
bool StartsWith(std::string_view text, std::string_view prefix);
bool EndsWith(std::string_view text, std::string_view suffix);
std::string ToLower(std::string_view text);

// Strict parsers: the whole token must be a finite number / integer.
std::optional<double> ParseDouble(std::string_view token);
std::optional<long long> ParseInt(std::string_view token);
std::optional<unsigned long long> ParseUnsigned(std::string_view token);

// Comma-separated doubles, e.g. "--camera-params 500,500,320,240".
std::optional<std::vector<double>> ParseDoubleList(std::string_view text);

}  // namespace densesfm
