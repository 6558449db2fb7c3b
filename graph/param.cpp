#include "param.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <sstream>

#include "error.h"

namespace swg {

const char* param_type_name(ParamType t) {
  switch (t) {
    case ParamType::Bool: return "bool";
    case ParamType::Int: return "int";
    case ParamType::Float: return "float";
    case ParamType::String: return "string";
    case ParamType::Choice: return "choice";
    case ParamType::Floats: return "floats";
    case ParamType::Path: return "path";
  }
  return "?";
}

static const char* held_name(const ParamValue& v) {
  switch (v.index()) {
    case 0: return "a bool";
    case 1: return "an int";
    case 2: return "a float";
    case 3: return "a string";
    default: return "a list";
  }
}

namespace {

std::string number_text(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

// "" where a number is in the spec's range, else why not.
std::string in_range(const ParamSpec& spec, double x) {
  const bool above = spec.min_open ? x > spec.min : x >= spec.min;
  const bool below = spec.max_open ? x < spec.max : x <= spec.max;
  if (above && below) return "";
  if (!spec.min_open && !spec.max_open) {
    if (std::isinf(spec.max)) return number_text(x) + " is below its least, " + number_text(spec.min);
    if (std::isinf(spec.min)) return number_text(x) + " is above its most, " + number_text(spec.max);
    return number_text(x) + " is outside " + number_text(spec.min) + " to " + number_text(spec.max);
  }
  std::string lower = std::isinf(spec.min) ? "" : (spec.min_open ? "more than " : "at least ") + number_text(spec.min);
  std::string upper = std::isinf(spec.max) ? "" : (spec.max_open ? "less than " : "at most ") + number_text(spec.max);
  return "must be " + lower + (lower.empty() || upper.empty() ? "" : " and ") + upper + ", not " + number_text(x);
}

}  // namespace

std::string coerce(const ParamSpec& spec, ParamValue& v) {
  auto wrong = [&] {
    return std::string("expects ") + param_type_name(spec.type) + ", got " + held_name(v) + " (" +
           to_string(v) + ")";
  };
  switch (spec.type) {
    case ParamType::Bool:
      return std::holds_alternative<bool>(v) ? "" : wrong();
    case ParamType::Int: {
      if (auto* s = std::get_if<std::string>(&v))  // an int that also takes words (frame: first)
        if (std::find(spec.choices.begin(), spec.choices.end(), *s) != spec.choices.end()) return "";
      auto* i = std::get_if<int64_t>(&v);
      if (!i) return spec.choices.empty() ? wrong() : wrong() + "; or one of its words: " + spec.choices.front() +
                                                      (spec.choices.size() > 1 ? ", " + spec.choices[1] : "");
      // Every Int parameter is used as a C++ int (a size, a count, a frame): wider is a typo, not a wrap.
      if (*i > std::numeric_limits<int32_t>::max() || *i < std::numeric_limits<int32_t>::min())
        return to_string(v) + " is beyond the integers a parameter takes (-2147483648 to 2147483647)";
      return in_range(spec, double(*i));
    }
    case ParamType::Float:
      if (auto* i = std::get_if<int64_t>(&v)) v = double(*i);
      if (auto* d = std::get_if<double>(&v)) return std::isfinite(*d) ? in_range(spec, *d) : "must be finite";
      if (auto* s = std::get_if<std::string>(&v)) {  // a float that also takes words (size: auto)
        if (std::find(spec.choices.begin(), spec.choices.end(), *s) != spec.choices.end()) return "";
        // YAML 1.1 reads 5e-1 (no dot) as a string: a number written so is still a number.
        char* end = nullptr;
        const double d = std::strtod(s->c_str(), &end);
        if (!s->empty() && end == s->c_str() + s->size() && std::isfinite(d)) {
          v = d;
          return "";
        }
        if (!spec.choices.empty()) return "expects a number or " + spec.choices.front() + ", got '" + *s + "'";
      }
      return wrong();
    case ParamType::String:
    case ParamType::Path:
      return std::holds_alternative<std::string>(v) ? "" : wrong();
    case ParamType::Choice: {
      auto* s = std::get_if<std::string>(&v);
      if (!s) return wrong();
      if (std::find(spec.choices.begin(), spec.choices.end(), *s) != spec.choices.end()) return "";
      std::string all;
      for (const auto& c : spec.choices) all += (all.empty() ? "" : ", ") + c;
      return "'" + *s + "' is not one of: " + all;
    }
    case ParamType::Floats: {
      if (auto* d = std::get_if<double>(&v)) v = std::vector<double>{*d};
      else if (auto* i = std::get_if<int64_t>(&v)) v = std::vector<double>{double(*i)};
      auto* list = std::get_if<std::vector<double>>(&v);
      if (!list) return wrong();
      if (spec.size && int(list->size()) != spec.size)
        return "expects " + std::to_string(spec.size) + " numbers, got " + std::to_string(list->size());
      for (double x : *list)
        if (!std::isfinite(x)) return "must be finite";
      return "";
    }
  }
  return wrong();
}

std::string to_string(const ParamValue& v) {
  std::ostringstream os;
  os.precision(17);
  switch (v.index()) {
    case 0: os << (std::get<bool>(v) ? "true" : "false"); break;
    case 1: os << std::get<int64_t>(v); break;
    case 2: os << std::get<double>(v); break;
    case 3: os << std::get<std::string>(v); break;
    default: {
      os << "[";
      const auto& l = std::get<std::vector<double>>(v);
      for (size_t i = 0; i < l.size(); ++i) os << (i ? ", " : "") << l[i];
      os << "]";
    }
  }
  return os.str();
}

void hash_param(Hasher& h, const ParamValue& v) {
  h.i64(static_cast<int64_t>(v.index()));
  switch (v.index()) {
    case 0: h.i64(std::get<bool>(v)); break;
    case 1: h.i64(std::get<int64_t>(v)); break;
    case 2: h.f64(std::get<double>(v)); break;
    case 3: h.str(std::get<std::string>(v)); break;
    default: {
      const auto& l = std::get<std::vector<double>>(v);
      h.i64(static_cast<int64_t>(l.size()));
      for (double x : l) h.f64(x);
    }
  }
}

const ParamValue& KeyedParam::at(int frame) const {
  auto it = keys.upper_bound(frame);
  if (it == keys.begin()) return base;
  return std::prev(it)->second;
}

const ParamValue& Params::get(const std::string& name) const {
  for (size_t i = 0; i < specs_->size(); ++i)
    if ((*specs_)[i].name == name) return *values_[i];
  throw GraphError("no parameter '" + name + "'", "", name);
}

bool Params::keyed_here(const std::string& name) const {
  for (size_t i = 0; i < specs_->size(); ++i)
    if ((*specs_)[i].name == name) return i < keyed_here_.size() && keyed_here_[i];
  throw GraphError("no parameter '" + name + "'", "", name);
}

}  // namespace swg
