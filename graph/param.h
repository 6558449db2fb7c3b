// Parameters: typed values with optional per-frame keys. A key at frame k
// holds from k until the next key (a user's correction at 37 is a key at 37).
#pragma once
#include <cstdint>
#include <map>
#include <limits>
#include <string>
#include <variant>
#include <vector>

#include "hash.h"

namespace swg {

enum class ParamType { Bool, Int, Float, String, Choice, Floats, Path };
const char* param_type_name(ParamType t);

using ParamValue = std::variant<bool, int64_t, double, std::string, std::vector<double>>;

struct ParamSpec {
  std::string name;
  ParamType type;
  ParamValue default_value;
  std::string doc;
  std::vector<std::string> choices;  // Choice: the values; Float, Int: words it takes besides numbers (auto)
  int size = 0;                      // Floats: required length (0 = any)
  // Int and Float: the values it takes (a value outside is the graph's error, never clamped in compute()).
  double min = -std::numeric_limits<double>::infinity(), max = std::numeric_limits<double>::infinity();
  bool min_open = false, max_open = false;  // min itself, or max itself, is outside (a sigma: more than 0)
};

// Converts v to the spec's type where that is lossless (an int given for a
// float); returns an empty string on success, else why it does not fit.
std::string coerce(const ParamSpec& spec, ParamValue& v);
std::string to_string(const ParamValue& v);
void hash_param(Hasher& h, const ParamValue& v);

struct KeyedParam {
  ParamValue base;
  std::map<int, ParamValue> keys;
  const ParamValue& at(int frame) const;
  bool keyed_at(int frame) const { return keys.count(frame) > 0; }
};

// The parameter values of one node in force at one frame.
class Params {
 public:
  Params() = default;
  Params(const std::vector<ParamSpec>* specs, std::vector<const ParamValue*> values,
         std::vector<bool> keyed_here = {})
      : specs_(specs), values_(std::move(values)), keyed_here_(std::move(keyed_here)) {}
  const ParamValue& get(const std::string& name) const;
  // Has the parameter a key at exactly this frame? (Track restarts at a pose key.)
  bool keyed_here(const std::string& name) const;
  bool boolean(const std::string& name) const { return std::get<bool>(get(name)); }
  int64_t integer(const std::string& name) const { return std::get<int64_t>(get(name)); }
  double number(const std::string& name) const { return std::get<double>(get(name)); }
  // A Float or an Int that holds one of its words instead of a number (size: auto, frame: first).
  bool is_word(const std::string& name) const { return std::holds_alternative<std::string>(get(name)); }
  const std::string& string(const std::string& name) const { return std::get<std::string>(get(name)); }
  const std::vector<double>& floats(const std::string& name) const {
    return std::get<std::vector<double>>(get(name));
  }
  // The graph's frames, for a parameter that names one by a word (FrameHold's frame: first): set by the engine.
  void set_range(int first, int last) { range_first_ = first, range_last_ = last; }
  int range_first() const { return range_first_; }
  int range_last() const { return range_last_; }

 private:
  int range_first_ = 0, range_last_ = 0;
  const std::vector<ParamSpec>* specs_ = nullptr;
  std::vector<const ParamValue*> values_;
  std::vector<bool> keyed_here_;
};

}  // namespace swg
