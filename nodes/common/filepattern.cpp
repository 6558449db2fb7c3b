#include "nodes/common/filepattern.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <regex>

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
  int width = tok[0] == '#' ? int(tok.size()) : (m.str(1).empty() ? 0 : std::stoi(m.str(1)));
  char buf[64];
  width = std::min(width, 32);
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
