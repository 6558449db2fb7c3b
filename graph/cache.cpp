#include "cache.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>


#include <OpenImageIO/imageio.h>

#include "error.h"
#include "fileio.h"

namespace fs = std::filesystem;

namespace swg {

namespace {

constexpr const char* kActionMagic = "swgraph-action 2";  // 2: the key inside the checksummed body

constexpr const char* kChannelOrder = "swgraph:channels";

std::string join_channels(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : "\n") + n;
  return out;
}

std::vector<std::string> split_channels(const std::string& joined) {
  std::vector<std::string> out;
  size_t start = 0;
  for (size_t end; (end = joined.find('\n', start)) != std::string::npos; start = end + 1)
    out.push_back(joined.substr(start, end - start));
  out.push_back(joined.substr(start));
  return out;
}

// The image's channels put into `order`; false unless `order` names exactly its channels.
bool reorder_channels(Image& im, const std::vector<std::string>& order) {
  if (order == im.channels) return true;
  const size_t nc = im.channels.size();
  if (order.size() != nc) return false;
  std::vector<size_t> from(nc);
  for (size_t c = 0; c < nc; ++c) {
    auto it = std::find(im.channels.begin(), im.channels.end(), order[c]);
    if (it == im.channels.end()) return false;
    from[c] = size_t(it - im.channels.begin());
  }
  PixelBuffer pixels(im.pixels.size());
  for (size_t i = 0; i < im.pixels.size(); i += nc)
    for (size_t c = 0; c < nc; ++c) pixels[i + c] = im.pixels[i + from[c]];
  im.pixels = std::move(pixels);
  im.channels = order;
  return true;
}

// "" or why not (the disk full, a size limit, the codec's own error).
std::string write_exr(const std::string& path, const Image& im, const std::string& compression) {
  std::string tmp = temporary_name(path);
  OIIO::ImageSpec spec = image_spec(im, OIIO::TypeDesc::FLOAT);
  spec.attribute("compression", compression);
  // OpenEXR keeps channels sorted by name and OpenImageIO reads them back in its own order (W before L0.R):
  // the order as computed goes in the header, so that the value read back is the value, digest and all.
  spec.attribute(kChannelOrder, join_channels(im.channels));
  std::string why = write_image_file(tmp, spec, OIIO::TypeDesc::FLOAT, im.pixels.data());
  if (why.empty()) {
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) {
      fs::remove(tmp, ec);
      why = "cannot rename into place";
    }
  }
  return why;
}

bool read_exr(const std::string& path, Image& im) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) { (void)OIIO::geterror(); return false; }
  const OIIO::ImageSpec& spec = in->spec();
  im.width = spec.full_width;
  im.height = spec.full_height;
  im.data = Box{spec.x, spec.y, spec.x + spec.width, spec.y + spec.height};
  im.channels = spec.channelnames;
  im.pixels.assign(size_t(spec.width) * spec.height * spec.nchannels, 0.0f);
  bool ok = in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, im.pixels.data());
  if (!ok) (void)in->geterror();
  const std::string order = spec.get_string_attribute(kChannelOrder);
  in->close();
  if (ok && !order.empty()) ok = reorder_channels(im, split_channels(order));
  return ok;
}

bool use_exr(const Value& v) {
  auto* im = std::get_if<Image>(&v);
  return im && !im->data.empty() && im->nchannels() > 0;
}

}  // namespace

void write_file_atomic(const std::string& path, const std::string& bytes) {
  std::string tmp = temporary_name(path);
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    f.write(bytes.data(), std::streamsize(bytes.size()));
    f.close();
    if (!f) {
      const int error = errno;
      std::error_code ec;
      fs::remove(tmp, ec);
      throw GraphError("cannot write cache file " + path + ": " + std::strerror(error));
    }
  }
  fs::rename(tmp, path);
}

bool read_file(const std::string& path, std::string& out) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return false;
  std::ostringstream ss;
  ss << f.rdbuf();
  out = ss.str();
  return true;
}

Cache::Cache(std::string directory, int64_t memory_limit_bytes, std::string compression)
    : dir_(std::move(directory)), compression_(std::move(compression)), memory_limit_(memory_limit_bytes) {
  bool known = false;
  std::string names;
  for (const char* c : kCacheCompressions) {
    known = known || compression_ == c;
    names += (names.empty() ? "" : ", ") + std::string(c);
  }
  if (!known) throw GraphError("unknown cache compression '" + compression_ + "' (one of " + names + ")", "", "compression");
  if (!dir_.empty()) {
    fs::create_directories(fs::path(dir_) / "values");
    fs::create_directories(fs::path(dir_) / "actions");
  }
}

std::string Cache::value_path(const Digest& d, bool exr) const {
  std::string h = d.hex();
  return (fs::path(dir_) / "values" / h.substr(0, 2) / (h + (exr ? ".exr" : ".val"))).string();
}

std::string Cache::action_path(const Digest& key) const {
  std::string h = key.hex();
  return (fs::path(dir_) / "actions" / h.substr(0, 2) / (h + ".act")).string();
}

// The files of the cache's own layout, values/<2 hex>/... and actions/<2 hex>/...: nothing else in its folder
// (a user's renders beside it) is looked at, counted or removed.
static std::vector<fs::path> layout_files(const std::string& dir) {
  std::vector<fs::path> files;
  for (const char* sub : {"values", "actions"}) {
    std::error_code ec;
    const fs::path root = fs::path(dir) / sub;
    if (!fs::is_directory(root, ec)) continue;
    for (fs::recursive_directory_iterator it(root, ec), end; !ec && it != end; it.increment(ec))
      if (it->is_regular_file(ec) && it.depth() == 1) files.push_back(it->path());
  }
  return files;
}

// A name the cache gives: <32 hex>.exr or .val under values/<its first 2 hex>, <32 hex>.act under actions/.
static bool layout_name(const fs::path& p, Digest& d) {
  const std::string stem = p.stem().string(), ext = p.extension().string();
  const std::string kind = p.parent_path().parent_path().filename().string();
  if (!Digest::from_hex(stem, d) || d.hex() != stem || p.parent_path().filename().string() != stem.substr(0, 2))
    return false;
  return kind == "values" ? ext == ".exr" || ext == ".val" : kind == "actions" && ext == ".act";
}

// The key is inside the checksummed body: a valid record stored under another key's name is not believed.
static std::string encode_action(const Digest& key, const ActionRecord& r) {
  std::string body = std::string(kActionMagic) + "\nkey\t" + key.hex() + "\n";
  for (const auto& [name, d] : r.outputs) body += name + "\t" + d.hex() + "\n";
  Digest sum = hash_bytes(body.data(), body.size());
  return body + "sum\t" + sum.hex() + "\n";
}

static bool decode_action(const std::string& text, const Digest& key, ActionRecord& r) {
  size_t cut = text.rfind("sum\t");
  if (cut == std::string::npos || cut + 4 + 32 + 1 != text.size()) return false;
  Digest sum;
  if (!Digest::from_hex(std::string_view(text).substr(cut + 4, 32), sum)) return false;
  if (hash_bytes(text.data(), cut) != sum) return false;
  std::istringstream in(text.substr(0, cut));
  std::string line;
  if (!std::getline(in, line) || line != kActionMagic) return false;
  if (!std::getline(in, line) || line != "key\t" + key.hex()) return false;
  r.outputs.clear();
  while (std::getline(in, line)) {
    size_t tab = line.find('\t');
    Digest d;
    if (tab == std::string::npos || !Digest::from_hex(std::string_view(line).substr(tab + 1), d)) return false;
    r.outputs.emplace_back(line.substr(0, tab), d);
  }
  return true;
}

bool Cache::get_action(const Digest& key, ActionRecord& out) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = actions_.find(key);
    if (it != actions_.end()) {
      out = it->second;
      return true;
    }
  }
  if (dir_.empty()) return false;
  std::string text, path = action_path(key);
  if (!read_file(path, text)) return false;
  if (!decode_action(text, key, out)) {
    std::error_code ec;
    fs::remove(path, ec);
    return false;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  actions_[key] = out;
  return true;
}

void Cache::put_action(const Digest& key, const ActionRecord& record) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    actions_[key] = record;
  }
  if (dir_.empty()) return;
  Write w;
  w.path = action_path(key);
  w.bytes = encode_action(key, record);
  w.size = w.bytes.size();
  enqueue(std::move(w));  // after the values it names: a killed run leaves no record ahead of them
}

void Cache::remember(const Digest& d, const ValuePtr& v) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = memory_.find(d);
  if (it != memory_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second.pos);
    return;
  }
  size_t bytes = byte_size(*v);
  if (int64_t(bytes) > memory_limit_) return;
  lru_.push_front(d);
  memory_[d] = Slot{v, bytes, lru_.begin()};
  memory_bytes_ += int64_t(bytes);
  while (memory_bytes_ > memory_limit_ && !lru_.empty()) {
    auto victim = memory_.find(lru_.back());
    memory_bytes_ -= int64_t(victim->second.bytes);
    memory_.erase(victim);
    lru_.pop_back();
  }
}

Cache::~Cache() {
  {
    std::lock_guard<std::mutex> lock(write_mutex_);
    stopping_ = true;
  }
  write_ready_.notify_all();
  if (writer_.joinable()) writer_.join();  // the writer drains the queue before it stops
}

void Cache::enqueue(Write w) {
  std::unique_lock<std::mutex> lock(write_mutex_);
  write_done_.wait(lock, [&] { return queued_bytes_ < kQueuedBytes || writes_.empty(); });
  if (w.value && pending_.count(w.digest)) return;  // on its way already (another task made the same value)
  if (!writer_.joinable()) writer_ = std::thread([this] { writer_loop(); });
  if (w.value) pending_[w.digest] = w.value;
  queued_bytes_ += int64_t(w.size);
  writes_.push_back(std::move(w));
  write_ready_.notify_one();
}

void Cache::writer_loop() {
  std::unique_lock<std::mutex> lock(write_mutex_);
  for (;;) {
    write_ready_.wait(lock, [&] { return stopping_ || !writes_.empty(); });
    if (writes_.empty()) return;  // stopping, and nothing left to write
    Write w = std::move(writes_.front());
    writes_.pop_front();
    writing_ = true;
    lock.unlock();
    std::string failed;
    try {
      fs::create_directories(fs::path(w.path).parent_path());
      if (!w.value) {
        write_file_atomic(w.path, w.bytes);
      } else if (use_exr(*w.value)) {
        const std::string why = write_exr(w.path, std::get<Image>(*w.value), compression_);
        if (!why.empty()) failed = "cannot write cache image " + w.path + ": " + why;
      } else {
        write_file_atomic(w.path, serialize(*w.value));
      }
    } catch (const GraphError& e) {
      failed = e.message();
    } catch (const std::exception& e) {
      failed = "cannot write cache file " + w.path + " (" + e.what() + ")";
    }
    lock.lock();
    writing_ = false;
    queued_bytes_ -= int64_t(w.size);
    if (w.value) pending_.erase(w.digest);  // on disk now (or, if it failed, recomputed when next needed)
    if (!failed.empty() && write_error_.empty()) write_error_ = failed;
    write_done_.notify_all();
  }
}

void Cache::drain() {
  std::unique_lock<std::mutex> lock(write_mutex_);
  write_done_.wait(lock, [&] { return writes_.empty() && !writing_; });
}

void Cache::flush() {
  drain();
  std::lock_guard<std::mutex> lock(write_mutex_);
  if (!write_error_.empty()) {
    std::string message = std::move(write_error_);
    write_error_.clear();
    throw GraphError(message);
  }
}

ValuePtr Cache::get_value(const Digest& digest) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = memory_.find(digest);
    if (it != memory_.end()) {
      lru_.splice(lru_.begin(), lru_, it->second.pos);
      return it->second.value;
    }
  }
  if (dir_.empty()) return nullptr;
  ValuePtr waiting;
  {
    std::lock_guard<std::mutex> lock(write_mutex_);
    auto it = pending_.find(digest);
    if (it != pending_.end()) waiting = it->second;
  }
  if (waiting) {  // evicted from memory before its write: still the value
    remember(digest, waiting);
    return waiting;
  }
  for (bool exr : {true, false}) {
    std::string path = value_path(digest, exr);
    if (!fs::exists(path)) continue;
    Value v;
    bool ok;
    if (exr) {
      Image im;
      ok = read_exr(path, im);
      if (ok) v = std::move(im);
    } else {
      std::string bytes;
      ok = read_file(path, bytes) && deserialize(bytes, v);
    }
    if (ok && digest_of(v) == digest) {
      auto p = std::make_shared<const Value>(std::move(v));
      remember(digest, p);
      return p;
    }
    std::error_code ec;
    fs::remove(path, ec);  // damaged: the caller recomputes it
  }
  return nullptr;
}

bool Cache::has_value(const Digest& digest) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (memory_.count(digest)) return true;
  }
  if (dir_.empty()) return false;
  {
    std::lock_guard<std::mutex> lock(write_mutex_);
    if (pending_.count(digest)) return true;
  }
  return fs::exists(value_path(digest, true)) || fs::exists(value_path(digest, false));
}

int64_t Cache::put_value(const Digest& digest, const ValuePtr& value, bool to_disk) {
  remember(digest, value);
  if (dir_.empty() || !to_disk) return 0;
  Write w;
  w.path = value_path(digest, use_exr(*value));
  if (fs::exists(w.path)) return 0;  // content-addressed: already there
  w.value = value;
  w.digest = digest;
  w.size = byte_size(*value);
  const int64_t size = int64_t(w.size);
  enqueue(std::move(w));
  return size;
}

CacheStats Cache::stats() {
  drain();  // count what was asked for
  CacheStats s;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s.memory_values = int64_t(memory_.size());
    s.memory_bytes = memory_bytes_;
    s.memory_limit = memory_limit_;
  }
  if (dir_.empty()) return s;
  std::vector<std::pair<Digest, int64_t>> sizes;
  std::unordered_map<Digest, std::string, DigestHash> owner;
  for (const auto& p : layout_files(dir_)) {
    std::error_code ec;
    if (is_temporary_name(p.filename().string())) { ++s.temporaries; continue; }
    Digest d;
    if (!layout_name(p, d)) continue;
    auto ext = p.extension();
    if (ext == ".exr" || ext == ".val") {
      ++s.values;
      const int64_t n = int64_t(fs::file_size(p, ec));
      s.value_bytes += n;
      sizes.emplace_back(d, n);
    } else if (ext == ".act") {
      ++s.actions;
      std::string text;
      ActionRecord rec;
      if (!read_file(p.string(), text) || !decode_action(text, d, rec)) continue;
      for (const auto& [name, v] : rec.outputs) owner.emplace(v, name.substr(0, name.rfind('.')));
    }
  }
  for (const auto& [d, n] : sizes) {
    auto it = owner.find(d);
    CacheStats::Share& share = s.by_node[it == owner.end() ? std::string() : it->second];
    ++share.values;
    share.bytes += n;
  }
  return s;
}

VerifyReport Cache::verify() {
  drain();
  VerifyReport r;
  if (dir_.empty()) return r;
  for (const auto& p : layout_files(dir_)) {
    std::error_code ec;
    if (is_temporary_name(p.filename().string())) {  // left by a killed run: never valid
      fs::remove(p, ec);
      r.temporaries.push_back(p.string());
      continue;
    }
    Digest d;
    if (!layout_name(p, d)) continue;  // not the cache's: never touched
    auto ext = p.extension();
    bool ok = true;
    if (ext == ".act") {
      std::string text;
      ActionRecord rec;
      ok = read_file(p.string(), text) && decode_action(text, d, rec);
    } else {
      Value v;
      if (ok && ext == ".exr") {
        Image im;
        ok = read_exr(p.string(), im);
        if (ok) v = std::move(im);
      } else if (ok) {
        std::string bytes;
        ok = read_file(p.string(), bytes) && deserialize(bytes, v);
      }
      ok = ok && digest_of(v) == d;
    }
    ++r.checked;
    if (!ok) {
      fs::remove(p, ec);
      r.damaged.push_back(p.string());
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  memory_.clear();
  lru_.clear();
  memory_bytes_ = 0;
  actions_.clear();
  return r;
}

void Cache::clean() {
  drain();  // nothing written after the clean
  {
    std::lock_guard<std::mutex> lock(mutex_);
    memory_.clear();
    lru_.clear();
    memory_bytes_ = 0;
    actions_.clear();
  }
  if (dir_.empty()) return;
  for (const char* sub : {"values", "actions", "history"}) {
    std::error_code ec;
    fs::remove_all(fs::path(dir_) / sub, ec);
  }
  fs::create_directories(fs::path(dir_) / "values");
  fs::create_directories(fs::path(dir_) / "actions");
}

}  // namespace swg
