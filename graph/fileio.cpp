#include "fileio.h"

#include <atomic>
#include <cstdlib>
#include <filesystem>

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

}  // namespace swg
