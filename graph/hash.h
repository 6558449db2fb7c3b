// Content hashing for cache keys and value digests (XXH3, 128 bit).
#pragma once
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <xxhash.h>

namespace swg {

struct Digest {
  uint64_t hi = 0, lo = 0;
  bool operator==(const Digest& o) const { return hi == o.hi && lo == o.lo; }
  bool operator!=(const Digest& o) const { return !(*this == o); }
  bool operator<(const Digest& o) const { return hi != o.hi ? hi < o.hi : lo < o.lo; }
  bool null() const { return hi == 0 && lo == 0; }
  std::string hex() const;
  static bool from_hex(std::string_view s, Digest& out);
};

struct DigestHash {
  size_t operator()(const Digest& d) const { return static_cast<size_t>(d.lo ^ (d.hi * 0x9E3779B97F4A7C15ull)); }
};

// Streaming hasher. Every field is length- or type-prefixed so that
// concatenations cannot collide ("ab"+"c" vs "a"+"bc").
class Hasher {
 public:
  Hasher();
  ~Hasher();
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;

  Hasher& bytes(const void* data, size_t n);
  Hasher& str(std::string_view s);
  Hasher& i64(int64_t v);
  Hasher& f64(double v);
  Hasher& digest(const Digest& d);
  Digest finish() const;

 private:
  XXH3_state_t* state_;
};

Digest hash_bytes(const void* data, size_t n);

}  // namespace swg
