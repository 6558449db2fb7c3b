// One run's task graph: the (unit, frame) tasks a request needs, their inputs and dependencies, and the preflight of every fingerprint before any compute.
#include "engine_run.h"

namespace fs = std::filesystem;

namespace swg {

Task* Run::task(int unit, int frame) {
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

void Run::expand(const std::vector<std::pair<int, int>>& roots) {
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

void Run::fill_needs(Task* t) {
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

void Run::preflight() {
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

}  // namespace swg
