// SPDX-License-Identifier: MIT
// Integer fields of a JSON document (model files, trainer configs), read with their type and range
// checked. nlohmann's get<int> on a float, or on a number outside the type, is undefined
// behaviour (the model-file fuzzer found `"hidden": [1.7e113]`); these throw InvalidArgument
// naming the field instead. Templated on the JSON type, so this header needs no JSON library.
#pragma once
#include <cstdint>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "nkd/core/error.h"

namespace nkd {

/// `v` as JSON text for an error message, cut to 40 characters.
template <class Json>
std::string json_brief(const Json& v) {
  const std::string s = v.dump();
  return s.size() > 40 ? s.substr(0, 40) + "..." : s;
}

/// The value `v` of the field `what` as a T: an integer (not 2.0, not "2") within T's range.
template <class T, class Json>
T json_int_value(const Json& v, const std::string& what) {
  static_assert(std::is_integral<T>::value, "an integer type");
  if (!v.is_number_integer()) throw InvalidArgument(what + ": " + json_brief(v) + " is not an integer");
  // nlohmann keeps non-negative integers as uint64 and negative ones as int64.
  const bool fits = v.is_number_unsigned()
                        ? v.template get<uint64_t>() <= uint64_t(std::numeric_limits<T>::max())
                        : std::is_signed<T>::value && v.template get<int64_t>() >= int64_t(std::numeric_limits<T>::min());
  if (!fits) throw InvalidArgument(what + ": " + json_brief(v) + " is out of range");
  return v.is_number_unsigned() ? T(v.template get<uint64_t>()) : T(v.template get<int64_t>());
}

/// The field `key` of the object `j` as a T, or `def` where it is absent.
template <class T, class Json>
T json_int(const Json& j, const std::string& key, T def) {
  return j.contains(key) ? json_int_value<T>(j[key], key) : def;
}

/// The field `key` of `j` as a list of T (each element checked), or `def` where it is absent.
template <class T, class Json>
std::vector<T> json_int_list(const Json& j, const std::string& key, std::vector<T> def) {
  if (!j.contains(key)) return def;
  const auto& a = j[key];
  if (!a.is_array()) throw InvalidArgument(key + ": " + json_brief(a) + " is not a list");
  std::vector<T> out;
  for (size_t i = 0; i < a.size(); ++i) out.push_back(json_int_value<T>(a[i], key + "[" + std::to_string(i) + "]"));
  return out;
}

}  // namespace nkd
