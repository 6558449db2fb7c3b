#include "hash.h"

#include <cstdio>
#include <cstring>

namespace swg {

std::string Digest::hex() const {
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(hi),
                static_cast<unsigned long long>(lo));
  return buf;
}

bool Digest::from_hex(std::string_view s, Digest& out) {
  if (s.size() != 32) return false;
  auto parse = [](std::string_view part, uint64_t& v) {
    v = 0;
    for (char c : part) {
      int d;
      if (c >= '0' && c <= '9') d = c - '0';
      else if (c >= 'a' && c <= 'f') d = c - 'a' + 10;
      else return false;
      v = (v << 4) | static_cast<uint64_t>(d);
    }
    return true;
  };
  return parse(s.substr(0, 16), out.hi) && parse(s.substr(16), out.lo);
}

Hasher::Hasher() : state_(XXH3_createState()) { XXH3_128bits_reset(state_); }
Hasher::~Hasher() { XXH3_freeState(state_); }

Hasher& Hasher::bytes(const void* data, size_t n) {
  XXH3_128bits_update(state_, data, n);
  return *this;
}
Hasher& Hasher::str(std::string_view s) {
  i64(static_cast<int64_t>(s.size()));
  return bytes(s.data(), s.size());
}
Hasher& Hasher::i64(int64_t v) { return bytes(&v, sizeof v); }
Hasher& Hasher::f64(double v) {
  if (v == 0.0) v = 0.0;  // -0.0 and 0.0 are the same parameter value
  return bytes(&v, sizeof v);
}
Hasher& Hasher::digest(const Digest& d) {
  bytes(&d.hi, sizeof d.hi);
  return bytes(&d.lo, sizeof d.lo);
}
Digest Hasher::finish() const {
  XXH128_hash_t h = XXH3_128bits_digest(state_);
  return Digest{h.high64, h.low64};
}

Digest hash_bytes(const void* data, size_t n) {
  XXH128_hash_t h = XXH3_128bits(data, n);
  return Digest{h.high64, h.low64};
}

}  // namespace swg
