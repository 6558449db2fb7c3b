#include "nodes/common/filepattern.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <regex>

#include "graph/error.h"

namespace swg::filepattern {

namespace {
const std::regex& token() {
  static const std::regex re(R"(%(0?\d*)d|#+)");
  return re;
}
}  // namespace

bool has_frame_token(const std::string& pattern) { return std::regex_search(pattern, token()); }

std::string for_frame(const std::string& pattern, int frame) {
  std::smatch m;
  if (!std::regex_search(pattern, m, token())) return pattern;
  std::string tok = m.str(0);
  const std::string digits = m.str(1);
  const size_t width_text = tok[0] == '#' ? tok.size() : digits.size() > 3 ? 1000 : digits.empty() ? 0 : std::stoul(digits);
  if (width_text > 32)
    throw GraphError("the frame number in '" + pattern + "' is padded to more than 32 digits", "", "path", frame);
  const int width = int(width_text);
  char buf[64];
  if (frame < 0) std::snprintf(buf, sizeof buf, "-%0*d", std::max(0, width - 1), -frame);
  else std::snprintf(buf, sizeof buf, "%0*d", width, frame);
  return m.prefix().str() + buf + m.suffix().str();
}

bool is_movie(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".mp4" || ext == ".mov" || ext == ".avi" || ext == ".mkv" || ext == ".m4v" || ext == ".webm";
}

}  // namespace swg::filepattern
