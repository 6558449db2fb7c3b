// Content-addressed cache: a memory LRU of values in front of an on-disk
// store. Values are stored under their own digest (images as OpenEXR with
// their channels and data window, other values in a compact binary file), so
// reading one back re-derives its checksum; action records map a
// (node, frame) key to the digests of its outputs. Every write goes to a
// temporary file that is renamed into place, so a killed run never leaves a
// file that a later run would read as valid. Disk writes happen behind the
// computation, on a writer thread, in the order they were asked for: a value
// waiting for its write is still found (it is held until written), and
// flush() waits for them all and reports the first that failed.
#pragma once
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <list>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "hash.h"
#include "value.h"

namespace swg {

struct ActionRecord {
  // "node.output" -> value digest, in the unit's output order (the order is what a lookup reads; the names say
  // whose each value is, for `swgraph cache stats`)
  std::vector<std::pair<std::string, Digest>> outputs;
};

struct CacheStats {
  int64_t values = 0, value_bytes = 0, actions = 0, temporaries = 0;
  int64_t memory_values = 0, memory_bytes = 0, memory_limit = 0;
  // On disk by the node whose action record names a value (first record wins; "" for a value no record names).
  struct Share { int64_t values = 0, bytes = 0; };
  std::map<std::string, Share> by_node;
};

struct VerifyReport {
  int64_t checked = 0;
  std::vector<std::string> damaged;      // paths removed because they failed verification
  std::vector<std::string> temporaries;  // a killed run's temporary files, removed
};

// How the disk store compresses images (OpenEXR's lossless codecs). The writer's zlib ("zip") was most of a
// cached run's time on two cores: RLE writes the same images 3.7x faster at 1.5x the size (docs/engine.md).
inline constexpr const char* kCacheCompressions[] = {"rle", "zip", "zips", "piz", "none"};
inline constexpr const char* kDefaultCacheCompression = "rle";

class Cache {
 public:
  // An empty directory means memory only. compression: one of kCacheCompressions (a GraphError otherwise).
  Cache(std::string directory, int64_t memory_limit_bytes, std::string compression = kDefaultCacheCompression);
  ~Cache();  // waits for the writes asked for (their errors are lost here: call flush() to see them)
  Cache(const Cache&) = delete;
  Cache& operator=(const Cache&) = delete;
  const std::string& directory() const { return dir_; }
  const std::string& compression() const { return compression_; }

  bool get_action(const Digest& key, ActionRecord& out);
  void put_action(const Digest& key, const ActionRecord& record);

  // Memory, then disk (verified against the digest). Null when absent; a
  // damaged entry is deleted and reported as absent, never returned.
  ValuePtr get_value(const Digest& digest);
  // Returns the bytes (in memory) of what it queued for the disk: 0 kept in memory only or already there.
  int64_t put_value(const Digest& digest, const ValuePtr& value, bool to_disk = true);
  bool has_value(const Digest& digest);

  // Waits until every write asked for so far is on disk; throws a GraphError naming the first file that
  // could not be written since the last flush (the value stays usable in memory).
  void flush();

  CacheStats stats();  // by_node reads every action record on disk
  VerifyReport verify();
  void clean();

 private:
  struct Write {
    std::string path;
    ValuePtr value;     // an image (EXR) or another value (compact file)...
    std::string bytes;  // ...or an action record's text
    Digest digest;      // of the value
    size_t size = 0;    // bytes held in the queue
  };
  void enqueue(Write w);
  void writer_loop();
  void drain();  // flush() without the error
  std::string value_path(const Digest& d, bool exr) const;
  std::string action_path(const Digest& key) const;
  void remember(const Digest& d, const ValuePtr& v);

  std::string dir_;
  std::string compression_;
  int64_t memory_limit_;
  std::mutex mutex_;
  std::list<Digest> lru_;  // front = most recent
  struct Slot { ValuePtr value; size_t bytes; std::list<Digest>::iterator pos; };
  std::unordered_map<Digest, Slot, DigestHash> memory_;
  int64_t memory_bytes_ = 0;
  std::unordered_map<Digest, ActionRecord, DigestHash> actions_;

  // The writer: a FIFO of writes, the values in it by digest, and at most kQueuedBytes queued (a producer
  // waits beyond that, so memory stays bounded when the disk is slower than the nodes).
  static constexpr int64_t kQueuedBytes = int64_t(512) << 20;
  std::mutex write_mutex_;
  std::condition_variable write_ready_, write_done_;
  std::deque<Write> writes_;
  std::unordered_map<Digest, ValuePtr, DigestHash> pending_;
  int64_t queued_bytes_ = 0;
  bool writing_ = false, stopping_ = false;
  std::string write_error_;
  std::thread writer_;
};

// Atomic file write: temporary file in the same directory, then rename.
void write_file_atomic(const std::string& path, const std::string& bytes);
bool read_file(const std::string& path, std::string& out);

}  // namespace swg
