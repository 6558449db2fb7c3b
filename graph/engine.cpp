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

namespace fs = std::filesystem;

namespace swg {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// One thing in a cache key, kept apart so that --explain can say which changed.
struct Ingredient {
  std::string label;  // hashed: never an instance name
  std::string shown;  // for people
  Digest digest;
};

}  // namespace

// ---------------------------------------------------------------------------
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

// ---------------------------------------------------------------------------


Engine::Engine(Graph graph, std::shared_ptr<Cache> cache)
    : graph_(std::move(graph)), cache_(std::move(cache)), impl_(std::make_unique<Impl>()) {
  Impl& I = *impl_;
  I.engine = this;
  if (graph_.range.last < graph_.range.first)
    throw GraphError("frame range " + std::to_string(graph_.range.first) + "-" + std::to_string(graph_.range.last) +
                     " is empty");
  // Resolve types and parameters.
  for (size_t i = 0; i < graph_.nodes.size(); ++i) {
    const NodeInstance& inst = graph_.nodes[i];
    if (I.node_index.count(inst.name)) throw GraphError("duplicate node name", inst.name);
    I.node_index[inst.name] = int(i);
    NodeInfo info;
    info.inst = &inst;
    info.type = Registry::instance().find(inst.type);
    if (!info.type)
      throw GraphError("unknown node type '" + inst.type + "'" + suggest(inst.type, Registry::instance().names()),
                       inst.name, "type");
    const NodeSpec& spec = info.type->spec();
    for (const auto& [pname, kp] : inst.params)
      if (!spec.param(pname)) {
        std::vector<std::string> names;
        for (const auto& p : spec.params) names.push_back(p.name);
        for (const auto& p : spec.inputs) names.push_back(p.name);
        throw GraphError("unknown parameter '" + pname + "' for " + spec.type + suggest(pname, names), inst.name, pname);
      }
    for (const ParamSpec& ps : spec.params) {
      auto it = inst.params.find(ps.name);
      KeyedParam kp;
      kp.base = ps.default_value;
      if (it != inst.params.end()) kp = it->second;
      std::string why = coerce(ps, kp.base);
      // (The error's location names the parameter.)
      if (!why.empty()) throw GraphError(why, inst.name, ps.name);
      for (auto& [frame, v] : kp.keys) {
        why = coerce(ps, v);
        if (!why.empty()) throw GraphError(why, inst.name, ps.name, frame);
      }
      info.params.push_back(std::move(kp));
    }
    I.nodes.push_back(std::move(info));
  }
  // Connections: names and types.
  for (auto& info : I.nodes) {
    const NodeSpec& spec = info.type->spec();
    for (const auto& [in, conn] : info.inst->inputs)
      if (!spec.input(in)) {
        std::vector<std::string> names;
        for (const auto& p : spec.inputs) names.push_back(p.name);
        throw GraphError("unknown input '" + in + "' for " + spec.type + suggest(in, names), info.inst->name, in);
      }
    for (const PortSpec& port : spec.inputs) {
      auto it = info.inst->inputs.find(port.name);
      if (it == info.inst->inputs.end()) {
        if (!port.optional) throw GraphError("input '" + port.name + "' is not connected", info.inst->name, port.name);
        info.source.push_back(-1);
        continue;
      }
      const Connection& c = it->second;
      auto src = I.node_index.find(c.node);
      if (src == I.node_index.end())
        throw GraphError("input '" + port.name + "' connects to unknown node '" + c.node + "'", info.inst->name, port.name);
      const PortSpec* out = I.nodes[src->second].type->spec().output(c.output);
      if (!out)
        throw GraphError("input '" + port.name + "' connects to unknown output '" + c.node + "." + c.output + "'",
                         info.inst->name, port.name);
      if (out->type != port.type)
        throw GraphError(std::string("input '") + port.name + "' takes " + value_type_name(port.type) + " but " +
                             c.node + "." + c.output + " is " + value_type_name(out->type),
                         info.inst->name, port.name);
      info.source.push_back(src->second);
      info.connected.push_back(port.name);
    }
  }
  // Units: coupled groups first, then every other node alone.
  std::vector<int> group_of(I.nodes.size(), -1);
  for (size_t g = 0; g < graph_.groups.size(); ++g) {
    const CoupledGroup& grp = graph_.groups[g];
    if (grp.members.size() < 2) throw GraphError("a coupled group needs two or more nodes");
    if (grp.iterations < 1) throw GraphError("a coupled group needs iterations >= 1", grp.members[0], "iterations");
    UnitInfo u;
    u.group = int(g);
    for (const auto& m : grp.members) {
      auto it = I.node_index.find(m);
      if (it == I.node_index.end()) throw GraphError("coupled group names unknown node '" + m + "'", m);
      if (group_of[it->second] >= 0) throw GraphError("node is in two coupled groups", m);
      group_of[it->second] = int(g);
      u.members.push_back(it->second);
      u.label += (u.label.empty() ? "" : "+") + m;
    }
    I.units.push_back(std::move(u));
  }
  for (size_t n = 0; n < I.nodes.size(); ++n) {
    if (group_of[n] >= 0) continue;
    UnitInfo u;
    u.members.push_back(int(n));
    u.label = I.nodes[n].inst->name;
    I.units.push_back(std::move(u));
  }
  for (size_t ui = 0; ui < I.units.size(); ++ui) {
    UnitInfo& u = I.units[ui];
    for (size_t k = 0; k < u.members.size(); ++k) {
      NodeInfo& info = I.nodes[u.members[k]];
      info.unit = int(ui);
      info.member = int(k);
      info.output_offset = u.noutputs;
      u.noutputs += int(info.type->spec().outputs.size());
      u.sequential = u.sequential || info.type->spec().sequential;
      u.frame_free = u.frame_free && info.type->spec().frame_free;
    }
    u.frame_free = u.frame_free && !u.sequential;
    u.read_in_group.assign(size_t(u.noutputs), false);
    u.read.assign(size_t(u.noutputs), false);
  }
  for (const auto& info : I.nodes) {  // what a pass of a group must hand on to the group's members
    const NodeSpec& spec = info.type->spec();
    for (size_t p = 0; p < spec.inputs.size(); ++p) {
      const int src = info.source[p];
      if (src >= 0) {
        const NodeInfo& from = I.nodes[src];
        const std::string& output = info.inst->inputs.at(spec.inputs[p].name).output;
        I.units[from.unit].read[size_t(from.output_offset + from.type->spec().output_index(output))] = true;
      }
      if (src < 0 || I.nodes[src].unit != info.unit || info.inst->inputs.at(spec.inputs[p].name).offset != 0) continue;
      const NodeInfo& from = I.nodes[src];
      const std::string& output = info.inst->inputs.at(spec.inputs[p].name).output;
      I.units[info.unit].read_in_group[size_t(from.output_offset + from.type->spec().output_index(output))] = true;
    }
  }
  // A same-frame cycle between units can never be evaluated.
  std::vector<std::vector<std::pair<int, std::string>>> edges(I.units.size());  // unit -> (upstream unit, where)
  for (const auto& info : I.nodes) {
    const NodeSpec& spec = info.type->spec();
    for (size_t p = 0; p < spec.inputs.size(); ++p) {
      int src = info.source[p];
      if (src < 0) continue;
      const Connection& c = info.inst->inputs.at(spec.inputs[p].name);
      if (c.offset == 0 && I.nodes[src].unit != info.unit)
        edges[info.unit].push_back({I.nodes[src].unit, info.inst->name + "." + spec.inputs[p].name});
      if (c.offset == 0 && src == &info - I.nodes.data())
        throw GraphError("input '" + spec.inputs[p].name + "' connects the node to itself at the same frame",
                         info.inst->name, spec.inputs[p].name);
    }
  }
  std::vector<int> colour(I.units.size(), 0);
  std::vector<int> stack;
  std::function<void(int)> visit = [&](int u) {
    colour[u] = 1;
    stack.push_back(u);
    for (const auto& [v, where] : edges[u]) {
      if (colour[v] == 1) {
        std::string loop;
        auto it = std::find(stack.begin(), stack.end(), v);
        for (; it != stack.end(); ++it) loop += I.units[*it].label + " -> ";
        loop += I.units[v].label;
        size_t dot = where.find('.');
        throw GraphError("cycle outside a declared coupled group: " + loop +
                             " (declare these nodes coupled, or give a connection a frame offset)",
                         where.substr(0, dot), where.substr(dot + 1));
      }
      if (colour[v] == 0) visit(v);
    }
    stack.pop_back();
    colour[u] = 2;
  };
  for (size_t u = 0; u < I.units.size(); ++u)
    if (colour[u] == 0) visit(int(u));
}

Engine::~Engine() = default;

// ---------------------------------------------------------------------------
// One run: the task graph for a request, its keys and its evaluation.

namespace {

struct History {
  // unit label -> frame -> ingredients
  std::map<std::string, std::map<int, std::vector<std::pair<std::string, std::string>>>> entries;
};

History load_history(const std::string& path) {
  History h;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string unit, frame, label, digest;
    if (!std::getline(ls, unit, '\t') || !std::getline(ls, frame, '\t') || !std::getline(ls, label, '\t') ||
        !std::getline(ls, digest))
      continue;
    h.entries[unit][std::atoi(frame.c_str())].push_back({label, digest});
  }
  return h;
}

}  // namespace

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

  Task* task(int unit, int frame) {
    auto key = std::make_pair(unit, frame);
    auto it = tasks.find(key);
    if (it != tasks.end()) return it->second.get();
    auto t = std::make_unique<Task>();
    t->unit = unit;
    t->frame = frame;
    Task* p = t.get();
    tasks[key] = std::move(t);
    return p;
  }

  // Depth-first expansion with cycle detection across frames.
  void expand(const std::vector<std::pair<int, int>>& roots) {
    std::map<Task*, int> state;  // 1 = on the stack, 2 = finished
    struct Frame { Task* t; size_t next; };
    for (auto [unit, frame] : roots) {
      Task* root = task(unit, frame);
      if (state[root] == 2) continue;
      std::vector<Frame> stack{{root, 0}};
      state[root] = 1;
      fill_needs(root);
      while (!stack.empty()) {
        Frame& top = stack.back();
        if (top.next < top.t->deps.size()) {
          Task* d = top.t->deps[top.next++];
          int s = state[d];
          if (s == 1)
            throw GraphError("cycle across frames: " + I.units[d->unit].label + " at frame " +
                                 std::to_string(d->frame) + " needs itself",
                             I.nodes[I.units[d->unit].members[0]].inst->name, "", d->frame);
          if (s == 0) {
            state[d] = 1;
            fill_needs(d);
            stack.push_back({d, 0});
          }
          continue;
        }
        state[top.t] = 2;
        order.push_back(top.t);
        stack.pop_back();
      }
    }
    for (Task* t : order) {
      t->pending = int(t->deps.size());
      for (Task* d : t->deps) d->dependents.push_back(t);
    }
  }

  void fill_needs(Task* t) {
    const UnitInfo& u = I.units[t->unit];
    std::set<Task*> deps;
    for (size_t k = 0; k < u.members.size(); ++k) {
      int n = u.members[k];
      const NodeInfo& info = I.nodes[n];
      const NodeSpec& spec = info.type->spec();
      Params params = I.params_at(n, t->frame);
      std::vector<FrameNeed> needs;
      try {
        needs = info.type->needs(t->frame, params, info.connected);
      } catch (const GraphError& e) {
        throw GraphError(e.message(), info.inst->name, e.port(), t->frame);
      }
      for (const FrameNeed& need : needs) {
        const PortSpec* port = spec.input(need.input);
        if (!port) throw GraphError("needs unknown input '" + need.input + "'", info.inst->name, need.input, t->frame);
        int p = int(port - spec.inputs.data());
        int src = info.source[p];
        if (src < 0) continue;  // unconnected optional input
        const Connection& c = info.inst->inputs.at(need.input);
        int f = need.frame + c.offset;
        if (!graph.range.contains(f)) continue;  // outside the range there is nothing: the input is absent
        const NodeInfo& sinfo = I.nodes[src];
        if (sinfo.unit == t->unit && f == t->frame) continue;  // inside the coupled group, same frame
        Task* s = task(sinfo.unit, f);
        int out = sinfo.output_offset + sinfo.type->spec().output_index(c.output);
        t->needs.push_back({int(k), need.input, need.frame, s, out});
        deps.insert(s);
      }
    }
    if (u.sequential && t->frame > graph.range.first) {
      t->previous = task(t->unit, t->frame - 1);
      deps.insert(t->previous);
    }
    // Deterministic dependency order: by (unit, frame).
    t->deps.assign(deps.begin(), deps.end());
    std::sort(t->deps.begin(), t->deps.end(), [](Task* a, Task* b) {
      return a->unit != b->unit ? a->unit < b->unit : a->frame < b->frame;
    });
  }

  std::vector<Ingredient> ingredients(Task* t) {
    const UnitInfo& u = I.units[t->unit];
    std::vector<Ingredient> out;
    auto add = [&](std::string label, std::string shown, Digest d) {
      out.push_back({std::move(label), std::move(shown), d});
    };
    if (!u.frame_free) {
      Hasher h;
      h.i64(t->frame);
      add("frame", "frame", h.finish());
    }
    for (size_t k = 0; k < u.members.size(); ++k) {
      int n = u.members[k];
      const NodeInfo& info = I.nodes[n];
      const NodeSpec& spec = info.type->spec();
      std::string m = "m" + std::to_string(k) + ".";
      std::string who = u.members.size() > 1 ? info.inst->name + "." : "";
      {
        Hasher h;
        h.str(spec.type).i64(spec.version);
        add(m + "type", who + "node type " + spec.type + " version " + std::to_string(spec.version), h.finish());
      }
      Params params = I.params_at(n, t->frame);
      for (size_t p = 0; p < spec.params.size(); ++p) {
        const ParamSpec& ps = spec.params[p];
        if (ps.type == ParamType::Path) continue;  // files enter through the fingerprint, by content
        const KeyedParam& kp = info.params[p];
        Hasher h;
        hash_param(h, kp.at(t->frame));
        h.i64(kp.keyed_at(t->frame));  // a key here may mean more than its value (a restart)
        std::string shown = who + "parameter " + ps.name + " = " + to_string(kp.at(t->frame));
        auto key = kp.keys.upper_bound(t->frame);
        if (key != kp.keys.begin()) shown += " (key at frame " + std::to_string(std::prev(key)->first) + ")";
        add(m + "param." + ps.name, shown, h.finish());
      }
      Hasher fp;
      try {
        info.type->fingerprint(t->frame, params, graph.base_dir, fp);
      } catch (const GraphError& e) {
        throw GraphError(e.message(), info.inst->name, e.port(), e.has_frame() ? e.frame() : t->frame);
      }
      add(m + "source", who + "source data", fp.finish());
    }
    if (u.group >= 0) {
      const CoupledGroup& g = graph.groups[u.group];
      Hasher h;
      h.i64(g.iterations).f64(g.tolerance);
      // Which member reads which member's output: the needs above hold only what comes from outside the group,
      // so a group rewired inside (an input moved from one member's output to another's) needs its own key.
      for (size_t k = 0; k < u.members.size(); ++k) {
        const NodeInfo& info = I.nodes[u.members[k]];
        const NodeSpec& spec = info.type->spec();
        for (size_t i = 0; i < spec.inputs.size(); ++i) {
          const int src = info.source[i];
          if (src < 0 || I.nodes[src].unit != t->unit) continue;
          const Connection& c = info.inst->inputs.at(spec.inputs[i].name);
          h.i64(int64_t(k)).str(spec.inputs[i].name).i64(I.nodes[src].member).str(c.output).i64(c.offset);
        }
      }
      add("group", "coupled group settings and wiring", h.finish());
    }
    for (const auto& need : t->needs) {
      const NodeInfo& info = I.nodes[u.members[need.member]];
      int rel = need.need_frame - t->frame;
      std::string label = "m" + std::to_string(need.member) + ".in." + need.input + "@" + std::to_string(rel);
      const Connection& c = info.inst->inputs.at(need.input);
      std::string shown = "upstream " + c.node + "." + c.output + " at frame " +
                          std::to_string(need.source->frame) + " (input " +
                          (u.members.size() > 1 ? info.inst->name + "." : "") + need.input + ")";
      add(label, shown, need.source->digests[need.source_output]);
    }
    if (t->previous) {
      Hasher h;
      for (const Digest& d : t->previous->digests) h.digest(d);
      add("previous", "its own result at frame " + std::to_string(t->frame - 1), h.finish());
    }
    return out;
  }

  static Digest key_of(const std::vector<Ingredient>& ing) {
    Hasher h;
    h.str("swgraph-unit-key 1");
    for (const auto& i : ing) h.str(i.label).digest(i.digest);
    return h.finish();
  }

  // A value of a finished task: memory, disk, or, if it was lost or damaged (or kept at checkpoints only),
  // computed again. A sequential unit's frames missing before it are computed first, forward from the latest
  // one kept: a loop, not a recursion as deep as the frames missing.
  ValuePtr fetch(Task* t, int output) {
    if (ValuePtr v = cache.get_value(t->digests[output])) return v;
    std::vector<Task*> missing;
    for (Task* p = t->previous; p && !kept(p); p = p->previous) missing.push_back(p);
    for (auto it = missing.rbegin(); it != missing.rend(); ++it) fetch(*it, 0);  // (its previous is kept now)
    std::lock_guard<std::mutex> lock(t->mutex);
    if (ValuePtr v = cache.get_value(t->digests[output])) return v;
    // Kept in memory only (or lost, or damaged): compute it again, and count it.
    std::vector<ValuePtr> values = compute(t);
    store(t, values, key_of(ingredients(t)));
    recount_as_computed(t);
    return values[output];
  }

  // Whether the values a later frame may read back are all there: those the unit puts on disk (a value kept in
  // memory only is made again with its frame, from this one's previous, which walking back would not need).
  bool kept(Task* t) {
    const UnitInfo& u = I.units[t->unit];
    for (int n : u.members) {
      const NodeInfo& info = I.nodes[n];
      const NodeSpec& spec = info.type->spec();
      for (size_t o = 0; o < spec.outputs.size(); ++o)
        if (!spec.outputs[o].memory_only && !cache.has_value(t->digests[info.output_offset + o]))
          return false;
    }
    return true;
  }

  void store(Task* t, const std::vector<ValuePtr>& values, const Digest& key) {
    const UnitInfo& u = I.units[t->unit];
    ActionRecord rec;
    std::vector<Digest> digests(values.size());
    for (int n : u.members) {
      const NodeInfo& info = I.nodes[n];
      const auto& outs = info.type->spec().outputs;
      for (size_t o = 0; o < outs.size(); ++o) {
        size_t i = info.output_offset + o;
        digests[i] = digest_of(*values[i]);
        // On disk where a later run may need it without computing this unit: a sequential unit's every output
        // (its next frame's state), what a node reads, and a sink's record of its file. An output nothing
        // reads stays in memory; asked for later (a viewer, Graph.value), it is computed again from its inputs.
        const bool needed = u.sequential || u.group >= 0 || u.read[i] || info.type->spec().sink;
        const int every = info.type->spec().checkpoint_every;
        // (a number or a transform costs nothing to keep, and a run's report reads its flags back)
        const bool checkpoint = every <= 0 || !std::holds_alternative<Image>(*values[i]) || t->frame % every == 0 ||
                                t->frame == graph.range.last;
        const int64_t queued = cache.put_value(
            digests[i], values[i], info.type->spec().disk_cache && !outs[o].memory_only && needed && checkpoint);
        if (queued) {
          std::lock_guard<std::mutex> lock(report_mutex);
          report.nodes[info.inst->name].cache_bytes += queued;
        }
      }
      for (size_t o = 0; o < outs.size(); ++o)
        rec.outputs.push_back({info.inst->name + "." + outs[o].name, digests[info.output_offset + o]});
    }
    cache.put_action(key, rec);
    t->digests = std::move(digests);
  }

  // Evaluate a task's unit: one node, or a coupled group iterated.
  std::vector<ValuePtr> compute(Task* t) {
    const UnitInfo& u = I.units[t->unit];
    std::vector<ValuePtr> current(u.noutputs), previous_iteration(u.noutputs);
    std::vector<bool> ran(u.members.size(), false);
    int iterations = u.group >= 0 ? graph.groups[u.group].iterations : 1;
    double tolerance = u.group >= 0 ? graph.groups[u.group].tolerance : 0.0;
    int passes = 0;
    for (int it = 0; it < iterations; ++it) {
      ++passes;
      std::fill(ran.begin(), ran.end(), false);
      for (size_t k = 0; k < u.members.size(); ++k) {
        int n = u.members[k];
        const NodeInfo& info = I.nodes[n];
        const NodeSpec& spec = info.type->spec();
        Params params = I.params_at(n, t->frame);
        // Time spent getting inputs (a load from disk, or an evicted value computed again, which its own
        // node counts) is not this node's compute.
        double input_secs = 0;
        auto timed_fetch = [&](Task* source, int output) {
          const auto f0 = Clock::now();
          ValuePtr v = fetch(source, output);
          input_secs += seconds_since(f0);
          return v;
        };
        auto fetch_input = [&, k](const std::string& input, int frame) -> ValuePtr {
          const PortSpec* port = spec.input(input);
          if (!port) throw GraphError("asks for unknown input '" + input + "'", info.inst->name, input, t->frame);
          int src = info.source[port - spec.inputs.data()];
          if (src < 0) return nullptr;
          const Connection& c = info.inst->inputs.at(input);
          int f = frame + c.offset;
          const NodeInfo& sinfo = I.nodes[src];
          int out = sinfo.output_offset + sinfo.type->spec().output_index(c.output);
          if (sinfo.unit == t->unit && f == t->frame)  // inside the group
            return ran[sinfo.member] ? current[out] : previous_iteration[out];
          for (const auto& need : t->needs)
            if (need.member == int(k) && need.input == input && need.need_frame == frame)
              return timed_fetch(need.source, out);
          if (!graph.range.contains(f)) return nullptr;
          throw GraphError("asks for input '" + input + "' at frame " + std::to_string(frame) +
                               " that it did not declare it needs",
                           info.inst->name, input, t->frame);
        };
        auto own_output = [&](const std::string& output) {  // index among the unit's outputs
          int o = spec.output_index(output);
          if (o < 0) throw GraphError("asks for unknown output '" + output + "'", info.inst->name, output, t->frame);
          return info.output_offset + o;
        };
        auto previous = [&](const std::string& output) -> ValuePtr {
          const int o = own_output(output);
          // (what the next frame reads back is the unit's state: kept on disk, so that resuming needs no walk back)
          if (spec.outputs[size_t(o - info.output_offset)].memory_only)
            throw GraphError("reads its output '" + output + "' at the frame before, which is kept in memory only",
                             info.inst->name, output, t->frame);
          return t->previous ? timed_fetch(t->previous, o) : nullptr;
        };
        auto previous_pass = [&](const std::string& output) -> ValuePtr {
          const int o = own_output(output);
          return it > 0 ? previous_iteration[o] : nullptr;
        };
        // A pass that cannot be the group's last (the first of two or more: no convergence test follows
        // it) is only read by the group's members: what none of them reads may be left out.
        const bool later_pass_follows = u.group >= 0 && it == 0 && iterations > 1;
        auto read_in_group = [&](const std::string& output) { return bool(u.read_in_group[size_t(own_output(output))]); };
        ComputeContext ctx(t->frame, params, graph.base_dir, fetch_input, previous, previous_pass, later_pass_follows,
                           read_in_group);
        Outputs outs;
        auto t0 = Clock::now();
        try {
          outs = info.type->compute(ctx);
        } catch (const GraphError& e) {
          throw GraphError(e.message(), info.inst->name, e.port(), e.has_frame() ? e.frame() : t->frame);
        } catch (const std::exception& e) {
          throw GraphError(e.what(), info.inst->name, "", t->frame);
        }
        const double secs = std::max(0.0, seconds_since(t0) - input_secs);
        for (size_t o = 0; o < spec.outputs.size(); ++o) {
          auto found = outs.find(spec.outputs[o].name);
          if ((found == outs.end() || !found->second) && !ctx.wanted(spec.outputs[o].name)) {
            current[info.output_offset + o] = nullptr;  // left out: no member reads it, nor will
            continue;
          }
          if (found == outs.end() || !found->second)
            throw GraphError("did not produce output '" + spec.outputs[o].name + "'", info.inst->name,
                             spec.outputs[o].name, t->frame);
          if (type_of(*found->second) != spec.outputs[o].type)
            throw GraphError("produced the wrong type for output '" + spec.outputs[o].name + "'", info.inst->name,
                             spec.outputs[o].name, t->frame);
          // An image is 0 x 0 (nothing: a Read's missing frame as black) or at least 1 x 1; one 64 px wide and
          // 0 high is a maker's mistake that no node downstream is asked to handle.
          if (const auto* im = std::get_if<Image>(found->second.get());
              im && (im->width < 0 || im->height < 0 || (im->width == 0) != (im->height == 0)))
            throw GraphError("made an image of no size (" + std::to_string(im->width) + " x " +
                                 std::to_string(im->height) + " px)",
                             info.inst->name, spec.outputs[o].name, t->frame);
          current[info.output_offset + o] = found->second;
        }
        ran[k] = true;
        std::lock_guard<std::mutex> lock(report_mutex);
        report.nodes[info.inst->name].seconds += secs;
        report.nodes[info.inst->name].input_seconds += input_secs;
      }
      if (u.group >= 0 && it > 0 && it + 1 < iterations) {  // after the last pass there is nothing to decide
        bool changed = false;
        for (int o = 0; o < u.noutputs && !changed; ++o)  // outputs the pass before left out: not compared
          changed = current[o] && previous_iteration[o] &&
                    differs_by_more_than(*current[o], *previous_iteration[o], tolerance);
        if (!changed) break;
      }
      previous_iteration = current;
    }
    if (u.group >= 0) {
      std::lock_guard<std::mutex> lock(report_mutex);
      report.iterations[u.label][t->frame] = passes;
    }
    return current;
  }

  // Key, look up, compute what is missing. Returns whether it was cached.
  bool process(Task* t) {
    const UnitInfo& u = I.units[t->unit];
    std::vector<Ingredient> ing = ingredients(t);
    Digest key = key_of(ing);
    ActionRecord rec;
    bool hit = cache.get_action(key, rec) && int(rec.outputs.size()) == u.noutputs;
    if (hit) {
      std::vector<Digest> digests;
      for (const auto& [name, d] : rec.outputs) digests.push_back(d);
      for (int n : u.members) {
        const NodeInfo& info = I.nodes[n];
        if (!info.type->spec().sink) continue;
        // A sink's result counts only while what it wrote is still there.
        Outputs cached;
        const auto& outs = info.type->spec().outputs;
        for (size_t o = 0; o < outs.size() && hit; ++o) {
          ValuePtr v = cache.get_value(digests[info.output_offset + o]);
          if (!v) hit = false;
          else cached[outs[o].name] = v;
        }
        if (hit) hit = info.type->still_valid(cached);
      }
      if (hit) t->digests = std::move(digests);
    }
    if (!hit) {
      if (opts.cached_only) throw NotComputed("not computed yet", u.label, "", t->frame);
      std::vector<ValuePtr> values = compute(t);
      store(t, values, key);
    }
    count(t, hit);
    {
      std::lock_guard<std::mutex> lock(report_mutex);
      if (!hit && opts.explain) explain(t, ing);
      if (!opts.history.empty()) history_now[u.label][t->frame] = ing;
    }
    return hit;
  }

  void explain(Task* t, const std::vector<Ingredient>& ing) {
    const UnitInfo& u = I.units[t->unit];
    std::string head = u.label + " @" + std::to_string(t->frame) + ": ";
    auto unit_it = history_before.entries.find(u.label);
    if (unit_it == history_before.entries.end() || !unit_it->second.count(t->frame)) {
      explained.push_back({{t->unit, t->frame}, head + "not computed before"});
      return;
    }
    const auto& before = unit_it->second.at(t->frame);
    std::vector<std::string> why;
    for (const auto& i : ing) {
      auto b = std::find_if(before.begin(), before.end(), [&](const auto& p) { return p.first == i.label; });
      if (b == before.end()) why.push_back(i.shown + " (new)");
      else if (b->second != i.digest.hex()) why.push_back(i.shown);
    }
    for (const auto& [label, d] : before)
      if (std::none_of(ing.begin(), ing.end(), [&](const Ingredient& i) { return i.label == label; }))
        why.push_back(label + " (gone)");
    std::string line = head;
    if (why.empty()) line += "its cache entry was missing or damaged";
    else {
      line += "changed: ";
      for (size_t i = 0; i < why.size(); ++i) line += (i ? "; " : "") + why[i];
    }
    explained.push_back({{t->unit, t->frame}, line});
  }
  std::vector<std::pair<std::pair<int, int>, std::string>> explained;

  // A value made again because the memory cache had dropped it (or it was
  // kept in memory only, or was damaged): every compute counts.
  void recount_as_computed(Task* t) {
    std::lock_guard<std::mutex> lock(report_mutex);
    for (int n : I.units[t->unit].members) {
      const NodeInfo& info = I.nodes[n];
      auto& s = report.nodes[info.inst->name];
      int64_t k = int64_t(info.type->spec().outputs.size());
      if (t->counted_cached) s.cached -= k;  // it was a hit, but its value had to be made after all
      s.computed += k;
      s.frames_cached.erase(t->frame);
      s.frames_computed.insert(t->frame);
    }
    t->counted = true;
    t->counted_cached = false;
  }

  void count(Task* t, bool cached) {
    std::lock_guard<std::mutex> lock(report_mutex);
    for (int n : I.units[t->unit].members) {
      const NodeInfo& info = I.nodes[n];
      auto& s = report.nodes[info.inst->name];
      (cached ? s.cached : s.computed) += int64_t(info.type->spec().outputs.size());
      (cached ? s.frames_cached : s.frames_computed).insert(t->frame);
    }
    t->counted = true;
    t->counted_cached = cached;
  }  // (unit, frame) -> why

  void save_history() {
    if (opts.history.empty() || history_now.empty()) return;
    const std::string& to = opts.history_out.empty() ? opts.history : opts.history_out;
    History merged = opts.history_out.empty() ? load_history(opts.history) : History{};
    for (const auto& [unit, frames] : history_now)
      for (const auto& [frame, ing] : frames) {
        auto& list = merged.entries[unit][frame];
        list.clear();
        for (const auto& i : ing) list.push_back({i.label, i.digest.hex()});
      }
    std::ostringstream out;
    for (const auto& [unit, frames] : merged.entries)
      for (const auto& [frame, list] : frames)
        for (const auto& [label, d] : list) out << unit << '\t' << frame << '\t' << label << '\t' << d << '\n';
    fs::create_directories(fs::path(to).parent_path());
    write_file_atomic(to, out.str());
  }

  // Every fingerprint before any compute: a missing input file at frame 160
  // is reported now, not after an hour of work, and nothing is written.
  void preflight() {
    for (Task* t : order)
      for (int n : I.units[t->unit].members) {
        const NodeInfo& info = I.nodes[n];
        Hasher scratch;
        try {
          info.type->fingerprint(t->frame, I.params_at(n, t->frame), graph.base_dir, scratch);
        } catch (const GraphError& e) {
          throw GraphError(e.message(), info.inst->name, e.port(), e.has_frame() ? e.frame() : t->frame);
        }
      }
  }

  void execute() {
    preflight();
    if (opts.explain && !opts.history.empty()) history_before = load_history(opts.history);
    int jobs = opts.jobs > 0 ? opts.jobs : int(std::max(1u, std::thread::hardware_concurrency()));
    std::mutex m;
    std::condition_variable cv;
    // Lowest frame first, then dependency order: a frame's values are used
    // soon after they are made, so the working set stays a few frames deep and
    // the memory cache keeps what is needed.
    std::map<Task*, size_t> rank;
    for (size_t i = 0; i < order.size(); ++i) rank[order[i]] = i;
    auto before = [&](Task* a, Task* b) {
      return a->frame != b->frame ? a->frame < b->frame : rank[a] < rank[b];
    };
    std::set<Task*, decltype(before)> ready(before);
    for (Task* t : order)
      if (t->pending == 0) ready.insert(t);
    int64_t done = 0, total = int64_t(order.size());
    int running = 0;
    std::exception_ptr error;
    auto worker = [&] {
      std::unique_lock<std::mutex> lock(m);
      for (;;) {
        cv.wait(lock, [&] { return !ready.empty() || error || done == total || running == 0; });
        if (error || done == total) return;
        if (ready.empty()) return;  // nothing running and nothing ready: cannot happen in a DAG
        Task* t = *ready.begin();
        ready.erase(ready.begin());
        ++running;
        lock.unlock();
        bool cached = false;
        std::exception_ptr err;
        try {
          cached = process(t);
        } catch (...) {
          err = std::current_exception();
        }
        lock.lock();
        --running;
        if (err) {
          if (!error) error = err;
          cv.notify_all();
          return;
        }
        t->done = true;
        ++done;
        for (Task* d : t->dependents)
          if (--d->pending == 0) ready.insert(d);
        if (opts.progress) {
          Progress p{I.units[t->unit].label, t->frame, done, total, cached};
          lock.unlock();
          opts.progress(p);
          lock.lock();
        }
        cv.notify_all();
      }
    };
    std::vector<std::thread> threads;
    for (int i = 1; i < jobs; ++i) threads.emplace_back(worker);
    worker();
    for (auto& th : threads) th.join();
    std::exception_ptr write_error;  // the cache's writes finish whatever happened
    try {
      cache.flush();
    } catch (...) {
      write_error = std::current_exception();
    }
    // Keep what finished even when something failed, so a later run explains from it.
    save_history();
    if (error) std::rethrow_exception(error);
    if (write_error) std::rethrow_exception(write_error);
    if (done != total) throw GraphError("internal error: the scheduler stopped with work left");
  }
};

static std::vector<std::pair<int, int>> roots_for(Engine::Impl& I, const Graph& g, const std::vector<std::string>& nodes,
                                                  const std::vector<int>& frames) {
  std::vector<std::pair<int, int>> roots;
  for (const auto& name : nodes) {
    auto it = I.node_index.find(name);
    if (it == I.node_index.end()) throw GraphError("no node named '" + name + "'", name);
    for (int f : frames) {
      if (!g.range.contains(f))
        throw GraphError("frame " + std::to_string(f) + " is outside the graph's range " + std::to_string(g.range.first) +
                             "-" + std::to_string(g.range.last),
                         name, "", f);
      roots.push_back({I.nodes[it->second].unit, f});
    }
  }
  return roots;
}

RunReport Engine::run(const std::vector<std::string>& nodes, const std::vector<int>& frames, const RunOptions& opts) {
  std::vector<std::pair<std::string, std::vector<int>>> targets;
  for (const auto& n : nodes) targets.emplace_back(n, frames);
  return run(targets, opts);
}

RunReport Engine::run(const std::vector<std::pair<std::string, std::vector<int>>>& targets, const RunOptions& opts) {
  auto t0 = Clock::now();
  Run r(*impl_, graph_, *cache_, opts);
  std::vector<std::pair<int, int>> roots;
  for (const auto& [node, frames] : targets) {
    auto some = roots_for(*impl_, graph_, {node}, frames);
    roots.insert(roots.end(), some.begin(), some.end());
  }
  r.expand(roots);
  r.execute();
  // Explanations in graph order, then frame order, whatever order the threads finished in.
  std::sort(r.explained.begin(), r.explained.end());
  for (auto& [where, line] : r.explained) {
    r.report.explanations.push_back(std::move(line));
    r.report.explained_at.push_back(where);
  }
  r.report.seconds = seconds_since(t0);
  for (const auto& n : impl_->nodes) r.report.nodes[n.inst->name];  // every node listed, even if untouched
  return std::move(r.report);
}

ValuePtr Engine::value(const std::string& node, const std::string& output, int frame, const RunOptions& opts) {
  return values(node, output, {frame}, opts)[0];
}

std::vector<ValuePtr> Engine::values(const std::string& node, const std::string& output, const std::vector<int>& frames,
                                     const RunOptions& opts) {
  auto it = impl_->node_index.find(node);
  if (it == impl_->node_index.end()) throw GraphError("no node named '" + node + "'", node);
  const NodeInfo& info = impl_->nodes[it->second];
  int o = info.type->spec().output_index(output);
  if (o < 0) throw GraphError("no output '" + output + "'", node, output);
  Run r(*impl_, graph_, *cache_, opts);
  r.expand(roots_for(*impl_, graph_, {node}, frames));
  r.execute();
  std::vector<ValuePtr> out;
  for (int f : frames) out.push_back(r.fetch(r.task(info.unit, f), info.output_offset + o));
  return out;
}

}  // namespace swg
