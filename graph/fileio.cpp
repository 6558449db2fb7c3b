#include "fileio.h"

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <tuple>
#include <vector>

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>

#include <unistd.h>

#include <OpenImageIO/filesystem.h>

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

int remove_stale_temporaries(const std::string& folder) {
  int removed = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    const pid_t pid = pid_t(temporary_owner(e.path().filename().string()));
    std::error_code gone;
    if (pid > 0 && ::kill(pid, 0) != 0 && errno == ESRCH && fs::remove(e.path(), gone)) ++removed;
  }
  return removed;
}

namespace {

// The bytes to `path`, every call checked; "" or the reason.
std::string write_bytes(const std::string& path, const std::vector<unsigned char>& bytes) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) return std::strerror(errno);
  int error = 0;
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t k = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (k < 0) {
      if (errno == EINTR) continue;
      error = errno;
      break;
    }
    done += size_t(k);
  }
  if (::close(fd) != 0 && !error) error = errno;  // (NFS and some filesystems report a full disk only here)
  if (error) {
    ::unlink(path.c_str());
    return std::strerror(error);
  }
  return "";
}

}  // namespace

std::string image_format_problem(const std::string& path) {
  if (OIIO::ImageOutput::create(path)) return "";
  OIIO::geterror();  // (its text names the file, perhaps a temporary one: the reason is said below)
  const std::string ext = fs::path(path).extension().string();
  // "c.0001": a frame number, not an extension; ".c.tmp-PID-N": a temporary name for a file that has none
  if (ext.find_first_not_of(".0123456789") == std::string::npos || ext.rfind(kMarker, 0) == 0)
    return "the file name has no extension to choose an image format by (.exr, .png, .jpg, .tif, ...)";
  return "no image format is written as '" + ext + "' (.exr, .png, .jpg, .tif, ...)";
}

std::string write_file_bytes(const std::string& path, const std::vector<unsigned char>& bytes) {
  return write_bytes(path, bytes);
}

std::string write_image_file(const std::string& path, const OIIO::ImageSpec& spec, OIIO::TypeDesc data_type,
                             const void* data, std::vector<unsigned char>* encoded) {
  std::vector<unsigned char> bytes;
  OIIO::Filesystem::IOVecOutput memory(bytes);
  auto output = OIIO::ImageOutput::create(path);
  if (!output) return image_format_problem(path);
  const bool in_memory = output->supports("ioproxy") && output->set_ioproxy(&memory);
  bool ok = output->open(path, spec) && output->write_image(data_type, data);
  ok = output->close() && ok;
  std::string why = ok ? "" : output->geterror();
  if (ok && in_memory) why = write_bytes(path, bytes);
  if (ok && !in_memory) {
    struct stat st;
    if (::stat(path.c_str(), &st) != 0 || st.st_size <= 0) why = "the file was not written whole";
  }
  if (!why.empty()) ::unlink(path.c_str());
  if (encoded) *encoded = why.empty() && in_memory ? std::move(bytes) : std::vector<unsigned char>{};
  return why;
}

namespace {

// file_digest's memory: per path, the (size, mtime) its digest was taken at.
std::mutex digest_memo_mutex;
std::map<std::string, std::tuple<int64_t, int64_t, Digest>> digest_memo;

int64_t mtime_ns(const struct stat& st) { return int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec; }

}  // namespace

Digest file_digest(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return {};
  const int64_t mtime = mtime_ns(st);
  {
    std::lock_guard<std::mutex> lock(digest_memo_mutex);
    auto it = digest_memo.find(path);
    if (it != digest_memo.end() && std::get<0>(it->second) == int64_t(st.st_size) && std::get<1>(it->second) == mtime)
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
  std::lock_guard<std::mutex> lock(digest_memo_mutex);
  digest_memo[path] = {int64_t(st.st_size), mtime, d};
  return d;
}

Digest file_digest_of_written(const std::string& path, int64_t size, int64_t mtime,
                              const std::vector<unsigned char>& bytes) {
  if (size != int64_t(bytes.size())) return file_digest(path);
  Hasher h;
  h.bytes(bytes.data(), bytes.size());  // (the hash streams: the same digest as the file read in chunks)
  const Digest d = h.finish();
  std::lock_guard<std::mutex> lock(digest_memo_mutex);
  digest_memo[path] = {size, mtime, d};
  return d;
}

int movie_frames(const std::string& path) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) return -1;
  int n = in->spec().get_int_attribute("oiio:subimages", 0);
  if (n <= 0) {  // (not said: the last frame that can be sought, bisected)
    int lo = 0, hi = 1;
    while (in->seek_subimage(hi, 0) && hi < (1 << 24)) lo = hi, hi *= 2;
    while (hi - lo > 1) {
      const int mid = lo + (hi - lo) / 2;
      (in->seek_subimage(mid, 0) ? lo : hi) = mid;
    }
    n = lo + 1;
  }
  in->close();
  return n;
}

}  // namespace swg
