#include "node.h"

#include <algorithm>
#include <cctype>
#include <stdexcept>
#include <filesystem>
#include <mutex>

#include "error.h"

namespace swg {

namespace {
std::mutex registry_mutex;
}

const PortSpec* NodeSpec::input(const std::string& name) const {
  for (const auto& p : inputs)
    if (p.name == name) return &p;
  return nullptr;
}
const PortSpec* NodeSpec::output(const std::string& name) const {
  for (const auto& p : outputs)
    if (p.name == name) return &p;
  return nullptr;
}
const ParamSpec* NodeSpec::param(const std::string& name) const {
  for (const auto& p : params)
    if (p.name == name) return &p;
  return nullptr;
}
void NodeSpec::range(const std::string& name, double min, double max, Bound lower, Bound upper) {
  for (auto& p : params)
    if (p.name == name) {
      p.min = min, p.max = max;
      p.min_open = lower == Bound::Open, p.max_open = upper == Bound::Open;
      return;
    }
  throw std::logic_error(type + ": no parameter '" + name + "' to give a range");
}

int NodeSpec::output_index(const std::string& name) const {
  for (size_t i = 0; i < outputs.size(); ++i)
    if (outputs[i].name == name) return int(i);
  return -1;
}

const Image& ComputeContext::image(const std::string& name) const {
  ValuePtr v = input(name);
  if (!v) throw GraphError("input is not connected or has no value", "", name, frame_);
  auto* im = std::get_if<Image>(v.get());
  if (!im) throw GraphError("input is not an image", "", name, frame_);
  held_.push_back(std::move(v));  // the cache may drop its copy at any moment
  return *im;
}

std::vector<FrameNeed> NodeType::needs(int t, const Params&, const std::vector<std::string>& connected) const {
  std::vector<FrameNeed> out;
  for (const auto& name : connected) out.push_back({name, t});
  return out;
}

Registry& Registry::instance() {
  static Registry r;
  return r;
}

void Registry::add(std::shared_ptr<const NodeType> type) {
  std::lock_guard<std::mutex> lock(registry_mutex);
  types_[type->spec().type] = std::move(type);
}

const NodeType* Registry::find(const std::string& name) const {
  std::lock_guard<std::mutex> lock(registry_mutex);
  auto it = types_.find(name);
  return it == types_.end() ? nullptr : it->second.get();
}

std::vector<std::string> Registry::names() const {
  std::lock_guard<std::mutex> lock(registry_mutex);
  std::vector<std::string> out;
  for (const auto& kv : types_) out.push_back(kv.first);
  return out;
}

std::string suggest(const std::string& name, const std::vector<std::string>& candidates) {
  auto lower = [](std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
  };
  const std::string a = lower(name);
  size_t best = std::string::npos;
  std::string best_name;
  for (const auto& cand : candidates) {
    const std::string b = lower(cand);
    std::vector<size_t> row(b.size() + 1);
    for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
    for (size_t i = 1; i <= a.size(); ++i) {
      size_t diag = row[0];
      row[0] = i;
      for (size_t j = 1; j <= b.size(); ++j) {
        size_t up = row[j];
        row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
        diag = up;
      }
    }
    if (row[b.size()] < best) {
      best = row[b.size()];
      best_name = cand;
    }
  }
  if (best_name.empty() || best > std::max<size_t>(2, a.size() / 2)) return "";
  return " (did you mean '" + best_name + "'?)";
}

std::string resolve_path(const std::string& base_dir, const std::string& path) {
  std::filesystem::path p(path);
  if (p.is_absolute() || base_dir.empty()) return p.lexically_normal().string();
  return (std::filesystem::path(base_dir) / p).lexically_normal().string();
}

}  // namespace swg
