// The evaluator's shared structures (internal to graph/): the resolved nodes and units an Engine builds once,
// and one Run of a request, whose parts live in run_plan.cpp, run_keys.cpp, run_values.cpp and run_schedule.cpp.
#pragma once

#include "engine.h"
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>
#include <unordered_map>
#include "error.h"

namespace swg {

using Clock = std::chrono::steady_clock;

inline double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// One thing in a cache key, kept apart so that --explain can say which changed.
struct Ingredient {
  std::string label;  // hashed: never an instance name
  std::string shown;  // for people
  Digest digest;
};

// Static structure: nodes resolved to types, grouped into units (a lone node,
// or a coupled group evaluated as one).

struct NodeInfo {
  const NodeInstance* inst = nullptr;
  const NodeType* type = nullptr;
  std::vector<KeyedParam> params;          // in spec order, defaults filled in
  std::vector<std::string> connected;      // connected input names, spec order
  std::vector<int> source;                 // per spec input: node index or -1
  int unit = -1, member = 0;               // which unit, and position in it
  int output_offset = 0;                   // first output's index among the unit's outputs
};

struct UnitInfo {
  std::vector<int> members;  // node indices, in evaluation order
  int group = -1;            // index into graph.groups, or -1
  bool sequential = false;
  bool frame_free = true;  // no member reads the frame but through its inputs and parameters: no frame in its key
  int noutputs = 0;
  std::vector<bool> read_in_group;  // per unit output: a member reads it at the same frame (a coupled group)
  std::vector<bool> read;           // per unit output: some node's input is connected to it (any offset)
  std::string label;
};

struct Task {
  int unit = 0, frame = 0;
  struct Need { int member; std::string input; int need_frame; Task* source; int source_output; };
  std::vector<Need> needs;       // external (other task) values this task reads
  std::vector<Task*> deps;       // unique tasks that must finish first
  std::vector<Task*> dependents;
  Task* previous = nullptr;      // sequential: the same unit at t-1
  int pending = 0;
  std::vector<Digest> digests;   // per unit output, once done
  bool done = false;
  bool counted = false, counted_cached = false;  // for the run report
  std::mutex mutex;              // guards recomputation of damaged values
};

struct Engine::Impl {
  Engine* engine;
  std::vector<NodeInfo> nodes;
  std::vector<UnitInfo> units;
  std::unordered_map<std::string, int> node_index;

  Params params_at(int n, int t) const {
    const NodeInfo& info = nodes[n];
    std::vector<const ParamValue*> values;
    std::vector<bool> keyed_here;
    for (const auto& kp : info.params) {
      values.push_back(&kp.at(t));
      keyed_here.push_back(kp.keyed_at(t));
    }
    Params p(&info.type->spec().params, std::move(values), std::move(keyed_here));
    p.set_range(engine->graph().range.first, engine->graph().range.last);
    return p;
  }
};

struct History {
  // unit label -> frame -> ingredients
  std::map<std::string, std::map<int, std::vector<std::pair<std::string, std::string>>>> entries;
};

History load_history(const std::string& path);

class Run {
 public:
  Run(Engine::Impl& impl, const Graph& graph, Cache& cache, const RunOptions& opts)
      : I(impl), graph(graph), cache(cache), opts(opts) {}
  Engine::Impl& I;
  const Graph& graph;
  Cache& cache;
  const RunOptions& opts;
  std::map<std::pair<int, int>, std::unique_ptr<Task>> tasks;
  std::vector<Task*> order;  // dependencies before dependents
  RunReport report;
  std::mutex report_mutex;
  History history_before;
  std::map<std::string, std::map<int, std::vector<Ingredient>>> history_now;
  Task* task(int unit, int frame);
  // Depth-first expansion with cycle detection across frames.
  void expand(const std::vector<std::pair<int, int>>& roots);
  void fill_needs(Task* t);
  std::vector<Ingredient> ingredients(Task* t);
  static Digest key_of(const std::vector<Ingredient>& ing);
  // A value of a finished task: memory, disk, or, if it was lost or damaged (or kept at checkpoints only),
  // computed again. A sequential unit's frames missing before it are computed first, forward from the latest
  // one kept: a loop, not a recursion as deep as the frames missing.
  ValuePtr fetch(Task* t, int output);
  // Whether the values a later frame may read back are all there: those the unit puts on disk (a value kept in
  // memory only is made again with its frame, from this one's previous, which walking back would not need).
  bool kept(Task* t);
  void store(Task* t, const std::vector<ValuePtr>& values, const Digest& key);
  // Evaluate a task's unit: one node, or a coupled group iterated.
  std::vector<ValuePtr> compute(Task* t);
  // Key, look up, compute what is missing. Returns whether it was cached.
  bool process(Task* t);
  void explain(Task* t, const std::vector<Ingredient>& ing);
  std::vector<std::pair<std::pair<int, int>, std::string>> explained;  // (unit, frame) -> why
  // A value made again because the memory cache had dropped it (or it was
  // kept in memory only, or was damaged): every compute counts.
  void recount_as_computed(Task* t);
  void count(Task* t, bool cached);
  void save_history();
  // Every fingerprint before any compute: a missing input file at frame 160
  // is reported now, not after an hour of work, and nothing is written.
  void preflight();
  void execute();
};

}  // namespace swg
