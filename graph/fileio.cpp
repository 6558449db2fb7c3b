#include "fileio.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <tuple>
#include <vector>

#include <sys/stat.h>

#include <unistd.h>

namespace fs = std::filesystem;

namespace swg {

namespace {
std::atomic<uint64_t> counter{0};
constexpr const char* kMarker = ".tmp-";
}  // namespace

std::string temporary_name(const std::string& path) {
  fs::path p(path);
  return (p.parent_path() / ("." + p.stem().string() + kMarker + std::to_string(::getpid()) + "-" +
                             std::to_string(counter++) + p.extension().string()))
      .string();
}

bool is_temporary_name(const std::string& filename) {
  return !filename.empty() && filename[0] == '.' && filename.find(kMarker) != std::string::npos;
}

long temporary_owner(const std::string& filename) {
  if (!is_temporary_name(filename)) return 0;
  return std::atol(filename.c_str() + filename.find(kMarker) + 5);
}

OIIO::ImageSpec image_spec(const Image& im, OIIO::TypeDesc type) {
  OIIO::ImageSpec spec(im.data.width(), im.data.height(), im.nchannels(), type);
  spec.x = im.data.x0;
  spec.y = im.data.y0;
  spec.full_x = 0;
  spec.full_y = 0;
  spec.full_width = im.width;
  spec.full_height = im.height;
  spec.channelnames = im.channels;
  spec.alpha_channel = im.channel("A");
  spec.z_channel = im.channel("Z");
  spec.attribute("DateTime", "");  // OpenEXR would stamp the time otherwise
  return spec;
}

Digest file_digest(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return {};
  int64_t mtime = int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
  static std::mutex m;
  static std::map<std::string, std::tuple<int64_t, int64_t, Digest>> memo;
  {
    std::lock_guard<std::mutex> lock(m);
    auto it = memo.find(path);
    if (it != memo.end() && std::get<0>(it->second) == int64_t(st.st_size) && std::get<1>(it->second) == mtime)
      return std::get<2>(it->second);
  }
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return {};
  Hasher h;
  std::vector<char> buf(1 << 20);
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), f)) > 0) h.bytes(buf.data(), n);
  std::fclose(f);
  Digest d = h.finish();
  std::lock_guard<std::mutex> lock(m);
  memo[path] = {int64_t(st.st_size), mtime, d};
  return d;
}

}  // namespace swg
