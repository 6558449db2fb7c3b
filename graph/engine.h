// The evaluator: expands the (node, frame) pairs a request needs, keys each
// by content (type, version, parameters in force, fingerprint, upstream value
// digests), and computes only what the cache lacks, independent frames in
// parallel.
#pragma once
#include <functional>
#include <map>
#include <set>
#include <memory>
#include <string>
#include <vector>

#include "cache.h"
#include "graph.h"

namespace swg {

struct Progress {
  std::string node;  // node (or coupled group) name
  int frame;
  int64_t done, total;
  bool cached;
};

struct RunOptions {
  int jobs = 0;          // 0: all cores
  bool explain = false;  // collect why each (node, frame) was recomputed
  std::string history;   // where explanations compare against (per graph file); empty: none
  std::string history_out;  // where this run's own entries go, alone (a cluster's task); empty: into history
  bool cached_only = false;  // what the cache lacks is not computed: NotComputed (a viewer during a run)
  std::function<void(const Progress&)> progress;
};

struct NodeStats {
  int64_t computed = 0, cached = 0;  // (output, frame) evaluations
  double seconds = 0;        // in its own compute, not counting the inputs it waited for
  double input_seconds = 0;  // waiting for inputs: loaded from the disk cache, or recomputed once evicted
  int64_t cache_bytes = 0;   // values sent to the disk cache this run, bytes in memory (before compression)
  std::set<int> frames_computed, frames_cached;  // the frames it was evaluated at, by how
};

struct RunReport {
  double seconds = 0;
  std::map<std::string, NodeStats> nodes;
  std::vector<std::string> explanations;
  std::vector<std::pair<int, int>> explained_at;  // each explanation's (unit in graph order, frame): its place
  std::map<std::string, std::map<int, int>> iterations;  // coupled group -> frame -> passes run
};

class Engine {
 public:
  Engine(Graph graph, std::shared_ptr<Cache> cache);  // validates: throws GraphError
  ~Engine();
  const Graph& graph() const { return graph_; }

  // Evaluate every output of `nodes` at `frames`.
  RunReport run(const std::vector<std::string>& nodes, const std::vector<int>& frames, const RunOptions& opts);
  // The same, each node at frames of its own (a Write of a growing mosaic at the range's last frame only).
  RunReport run(const std::vector<std::pair<std::string, std::vector<int>>>& targets, const RunOptions& opts);
  // One output at one frame (computing what it needs).
  ValuePtr value(const std::string& node, const std::string& output, int frame, const RunOptions& opts);
  // One output at several frames in one run (a sequential node's frames each asked alone would walk its chain
  // back to the first frame every time).
  std::vector<ValuePtr> values(const std::string& node, const std::string& output, const std::vector<int>& frames,
                               const RunOptions& opts);

  struct Impl;

 private:
  Graph graph_;
  std::shared_ptr<Cache> cache_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace swg
