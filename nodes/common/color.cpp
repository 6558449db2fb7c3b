#include "nodes/common/color.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>

#include <OpenColorIO/OpenColorIO.h>

#include "graph/error.h"

namespace OCIO = OCIO_NAMESPACE;

namespace swg::color {

namespace {

OCIO::ConstConfigRcPtr builtin_config() {
  OCIO::ConfigRcPtr cfg = OCIO::Config::Create();
  cfg->setName("swgraph-builtin");
  auto add = [&](const char* name, OCIO::ConstTransformRcPtr to_linear, bool data) {
    OCIO::ColorSpaceRcPtr cs = OCIO::ColorSpace::Create();
    cs->setName(name);
    cs->setIsData(data);
    if (to_linear) cs->setTransform(to_linear, OCIO::COLORSPACE_DIR_TO_REFERENCE);
    cfg->addColorSpace(cs);
  };
  auto curve = [](double gamma, double offset) {
    // ExponentWithLinear decodes: encoded -> linear in its forward direction.
    OCIO::ExponentWithLinearTransformRcPtr t = OCIO::ExponentWithLinearTransform::Create();
    double g[4] = {gamma, gamma, gamma, 1.0}, o[4] = {offset, offset, offset, 0.0};
    t->setGamma(g);
    t->setOffset(o);
    return t;
  };
  add(kLinear, nullptr, false);
  add("sRGB", curve(2.4, 0.055), false);
  add("rec709", curve(1.0 / 0.45, 0.099), false);
  add("raw", nullptr, true);
  cfg->setRole(OCIO::ROLE_SCENE_LINEAR, kLinear);
  cfg->setRole(OCIO::ROLE_DEFAULT, kLinear);
  cfg->setRole(OCIO::ROLE_DATA, "raw");
  return cfg;
}

std::mutex mutex;

OCIO::ConstConfigRcPtr config() {
  static OCIO::ConstConfigRcPtr cfg = [] {
    const char* env = std::getenv("OCIO");
    if (env && *env) return OCIO::Config::CreateFromEnv();
    return builtin_config();
  }();
  return cfg;
}

// In the built-in config, "linear" names the reference; a studio config may
// call it something else, so "linear" maps to its scene_linear role.
std::string resolve(const OCIO::ConstConfigRcPtr& cfg, const std::string& name) {
  if (name == kLinear && !cfg->getColorSpace(kLinear)) {
    if (OCIO::ConstColorSpaceRcPtr cs = cfg->getColorSpace(OCIO::ROLE_SCENE_LINEAR)) return cs->getName();
  }
  return name;
}

OCIO::ConstCPUProcessorRcPtr processor(const std::string& from, const std::string& to, std::string* cache_id) {
  std::lock_guard<std::mutex> lock(mutex);
  static std::map<std::pair<std::string, std::string>, std::pair<OCIO::ConstCPUProcessorRcPtr, std::string>> memo;
  auto key = std::make_pair(from, to);
  auto it = memo.find(key);
  if (it == memo.end()) {
    OCIO::ConstConfigRcPtr cfg = config();
    std::string src = resolve(cfg, from), dst = resolve(cfg, to);
    for (const std::string* s : {&src, &dst})
      if (!cfg->getColorSpace(s->c_str()))
        throw GraphError("unknown colour space '" + *s + "' in OCIO config " + cfg->getName(), "", "colorspace");
    OCIO::ConstProcessorRcPtr p = cfg->getProcessor(src.c_str(), dst.c_str());
    it = memo.emplace(key, std::make_pair(p->getOptimizedCPUProcessor(OCIO::OPTIMIZATION_DEFAULT),
                                          std::string(p->getCacheID()))).first;
  }
  if (cache_id) *cache_id = it->second.second;
  return it->second.first;
}

}  // namespace

std::string default_space_for(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (ext == ".exr" || ext == ".hdr" || ext == ".pfm") return kLinear;
  return "sRGB";
}

Digest conversion_id(const std::string& from, const std::string& to) {
  std::string id;
  if (from != to) processor(from, to, &id);
  Hasher h;
  h.str(from == to ? "identity" : id);
  return h.finish();
}

void convert(Image& image, const std::string& from, const std::string& to) {
  if (from == to || image.pixels.empty()) return;
  int r = image.channel("R"), g = image.channel("G"), b = image.channel("B");
  if (r < 0 || g < 0 || b < 0) {
    // Grey images: convert Y as if it were R = G = B. A matte (A), a count or a depth is data, not colour:
    // written and read as it is, as a compositor's alpha is.
    if (image.channel("Y") < 0) return;
    r = g = b = image.channel("Y");
  }
  auto cpu = processor(from, to, nullptr);
  const long n = long(image.data.width()) * image.data.height();
  const long stride = image.nchannels() * long(sizeof(float));
  float* base = image.pixels.data();
  if (r == g) {
    // One channel: convert a packed RGB copy, keep its first channel.
    std::vector<float> rgb(size_t(n) * 3);
    for (long i = 0; i < n; ++i) rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = base[i * image.nchannels() + r];
    OCIO::PackedImageDesc desc(rgb.data(), n, 1, 3);
    cpu->apply(desc);
    for (long i = 0; i < n; ++i) base[i * image.nchannels() + r] = rgb[3 * i];
    return;
  }
  if (r == 0 && g == 1 && b == 2) {
    // Interleaved RGB first, other channels after: a packed image with a pixel stride.
    OCIO::PackedImageDesc packed(base, n, 1, OCIO::CHANNEL_ORDERING_RGB, OCIO::BIT_DEPTH_F32,
                                 ptrdiff_t(sizeof(float)), stride, stride * n);
    cpu->apply(packed);
    return;
  }
  // Unusual channel order: gather, convert, scatter.
  std::vector<float> rgb(size_t(n) * 3);
  const int nc = image.nchannels();
  for (long i = 0; i < n; ++i) {
    rgb[3 * i] = base[i * nc + r];
    rgb[3 * i + 1] = base[i * nc + g];
    rgb[3 * i + 2] = base[i * nc + b];
  }
  OCIO::PackedImageDesc d(rgb.data(), n, 1, 3);
  cpu->apply(d);
  for (long i = 0; i < n; ++i) {
    base[i * nc + r] = rgb[3 * i];
    base[i * nc + g] = rgb[3 * i + 1];
    base[i * nc + b] = rgb[3 * i + 2];
  }
}

}  // namespace swg::color

namespace swg::color {

std::vector<int> colour_channels(const Image& image) {
  const int r = image.channel("R"), g = image.channel("G"), b = image.channel("B");
  if (r >= 0 && g >= 0 && b >= 0) return {r, g, b};
  if (image.channel("Y") >= 0) return {image.channel("Y")};
  return {};
}

CodeTables code_tables(const std::vector<float>& levels, const std::string& from, const std::string& to) {
  CodeTables out;
  if (from == to) return out;
  OCIO::ConstCPUProcessorRcPtr cpu = processor(from, to, nullptr);
  if (cpu->hasChannelCrosstalk()) return out;  // a channel's result depends on the others: no table
  // Each level in all three channels at once (a grey ramp): with no crosstalk, channel c of the result
  // is what that level becomes in channel c, whatever the other two hold.
  std::vector<float> rgb(levels.size() * 3);
  for (size_t i = 0; i < levels.size(); ++i) rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = levels[i];
  OCIO::PackedImageDesc desc(rgb.data(), long(levels.size()), 1, 3);
  cpu->apply(desc);
  for (int c = 0; c < 3; ++c) {
    out[size_t(c)].resize(levels.size());
    for (size_t i = 0; i < levels.size(); ++i) out[size_t(c)][i] = rgb[3 * i + size_t(c)];
  }
  return out;
}

}  // namespace swg::color

namespace swg::color {

namespace {

// Finite floats in order as integers: a < b exactly when ordered(a) < ordered(b).
int64_t ordered(float x) {
  uint32_t u;
  std::memcpy(&u, &x, 4);
  return (u & 0x80000000u) ? -int64_t(u & 0x7fffffffu) : int64_t(u);
}

float from_ordered(int64_t k) {
  uint32_t u = k >= 0 ? uint32_t(k) : (uint32_t(-k) | 0x80000000u);
  float x;
  std::memcpy(&x, &u, 4);
  return x;
}

}  // namespace

std::shared_ptr<const Code8> Code8::make(const Scalar8& q) {
  auto c = std::shared_ptr<Code8>(new Code8());
  const float special[3] = {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                            -std::numeric_limits<float>::infinity()};
  std::vector<float> xs(special, special + 3);
  std::vector<uint8_t> codes;
  q(xs, codes);
  c->nan_ = codes[0], c->inf_ = codes[1], c->minus_inf_ = codes[2];
  // Each code's threshold by bisection over the finite floats, all 255 at once.
  const int64_t lowest = ordered(-std::numeric_limits<float>::max()), highest = ordered(std::numeric_limits<float>::max());
  xs = {from_ordered(lowest), from_ordered(highest)};
  q(xs, codes);
  c->low_ = codes[0];
  const int high = codes[1];
  c->high_ = uint8_t(high);
  std::vector<int64_t> lo(256, lowest), hi(256, highest);  // q(lo) < k <= q(hi), where k is reachable
  for (int k = 0; k < 256; ++k) {
    if (k <= c->low_) hi[size_t(k)] = lowest;        // every finite float reaches it
    else if (k > high) lo[size_t(k)] = highest;  // none does
  }
  for (;;) {
    std::vector<int> which;
    xs.clear();
    for (int k = 0; k < 256; ++k)
      if (hi[size_t(k)] - lo[size_t(k)] > 1) {
        which.push_back(k);
        xs.push_back(from_ordered(lo[size_t(k)] + (hi[size_t(k)] - lo[size_t(k)]) / 2));
      }
    if (which.empty()) break;
    q(xs, codes);
    for (size_t i = 0; i < which.size(); ++i) {
      const size_t k = size_t(which[i]);
      const int64_t mid = lo[k] + (hi[k] - lo[k]) / 2;
      (codes[i] >= k ? hi[k] : lo[k]) = mid;
    }
  }
  c->threshold_.assign(257, std::numeric_limits<float>::infinity());  // [k]: the least float coded >= k
  for (int k = 1; k < 256; ++k)
    if (k <= high) c->threshold_[size_t(k)] = from_ordered(hi[size_t(k)]);
  c->threshold_[0] = -std::numeric_limits<float>::infinity();
  // Buckets over the non-negative floats up to the last threshold: the code at a bucket's start and the
  // thresholds inside it (a few at most), so a pixel costs one lookup and a comparison or two.
  float top = 0;
  for (int k = 1; k < 256; ++k)
    if (std::isfinite(c->threshold_[size_t(k)])) top = std::max(top, c->threshold_[size_t(k)]);
  const size_t buckets = size_t(ordered(std::max(top, 0.0f)) >> kShift) + 1;
  c->buckets_.resize(buckets);
  for (size_t b = 0; b < buckets; ++b) {
    const float start = from_ordered(int64_t(b) << kShift), end = from_ordered(int64_t(b + 1) << kShift);
    Bucket& B = c->buckets_[b];
    B.base = uint8_t(c->slow(start));
    const int first = B.base + 1;
    int n = 0;
    while (first + n < 256 && c->threshold_[size_t(first + n)] < end) ++n;
    if (n > 255) return nullptr;
    B.first = uint16_t(first), B.count = uint8_t(n);
  }
  // The table is exact only where q rises with x: checked on a dense sample and at every threshold.
  xs.clear();
  for (int64_t k = ordered(-4.0f); k <= ordered(4.0f); k += 1 << 14) xs.push_back(from_ordered(k));
  for (float x : {-0.0f, 0.0f, 1.0f, 2.0f, 1e30f, std::numeric_limits<float>::max()}) xs.push_back(x);
  for (int k = 1; k < 256; ++k)
    if (std::isfinite(c->threshold_[size_t(k)])) {
      const int64_t o = ordered(c->threshold_[size_t(k)]);
      xs.push_back(from_ordered(o));
      if (o > lowest) xs.push_back(from_ordered(o - 1));
    }
  q(xs, codes);
  for (size_t i = 0; i < xs.size(); ++i)
    if (c->encode(xs[i]) != codes[i]) return nullptr;
  return c;
}

int Code8::slow(float x) const {
  return int(std::upper_bound(threshold_.begin() + 1, threshold_.begin() + 256, x) - (threshold_.begin() + 1));
}

std::shared_ptr<const Code8> encoder8(const std::string& from, const std::string& to, int channel,
                                      const Quantize8& quantize) {
  static std::mutex memo_mutex;
  static std::map<std::tuple<std::string, std::string, int>, std::shared_ptr<const Code8>> memo;
  {
    std::lock_guard<std::mutex> lock(memo_mutex);
    auto it = memo.find({from, to, channel});
    if (it != memo.end()) return it->second;
  }
  std::shared_ptr<const Code8> made;
  if (from == to || channel < 0) {
    made = Code8::make([&](const std::vector<float>& xs, std::vector<uint8_t>& codes) {
      codes.resize(xs.size());
      quantize(xs.data(), codes.data(), xs.size());
    });
  } else {
    OCIO::ConstCPUProcessorRcPtr cpu = processor(from, to, nullptr);
    if (!cpu->hasChannelCrosstalk())
      made = Code8::make([&](const std::vector<float>& xs, std::vector<uint8_t>& codes) {
        std::vector<float> rgb(xs.size() * 3, 0.0f), one(xs.size());
        for (size_t i = 0; i < xs.size(); ++i) rgb[3 * i + size_t(channel)] = xs[i];
        OCIO::PackedImageDesc desc(rgb.data(), long(xs.size()), 1, 3);
        cpu->apply(desc);
        for (size_t i = 0; i < xs.size(); ++i) one[i] = rgb[3 * i + size_t(channel)];
        codes.resize(xs.size());
        quantize(one.data(), codes.data(), xs.size());
      });
  }
  std::lock_guard<std::mutex> lock(memo_mutex);
  return memo[{from, to, channel}] = made;
}

}  // namespace swg::color
