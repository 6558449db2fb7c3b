// An Engine: a graph's nodes resolved to their types and parameters, checked, and grouped into units (a lone
// node, or a coupled group evaluated as one); a request runs as one Run (engine_run.h).
#include "engine.h"

#include "engine_run.h"

namespace swg {

namespace {

// Each node's type found and its parameters coerced to their declarations (defaults filled in, keys too).
void resolve_nodes(Engine::Impl& I, const Graph& graph) {
  for (size_t i = 0; i < graph.nodes.size(); ++i) {
    const NodeInstance& inst = graph.nodes[i];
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
}

// Each input connected to an output that exists and carries its type; an optional input may be left open.
void check_connections(Engine::Impl& I) {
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
}

// Units: coupled groups first, then every other node alone; each node's place in its unit.
void build_units(Engine::Impl& I, const Graph& graph) {
  std::vector<int> group_of(I.nodes.size(), -1);
  for (size_t g = 0; g < graph.groups.size(); ++g) {
    const CoupledGroup& grp = graph.groups[g];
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
}

// Which of a unit's outputs some node reads, and which a pass of a coupled group must hand on to its members.
void mark_reads(Engine::Impl& I) {
  for (const auto& info : I.nodes) {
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
}

// A same-frame cycle between units can never be evaluated: the first found is named, with a connection on it.
void check_same_frame_cycles(Engine::Impl& I) {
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

}  // namespace

Engine::Engine(Graph graph, std::shared_ptr<Cache> cache)
    : graph_(std::move(graph)), cache_(std::move(cache)), impl_(std::make_unique<Impl>()) {
  Impl& I = *impl_;
  I.engine = this;
  if (graph_.range.last < graph_.range.first)
    throw GraphError("frame range " + std::to_string(graph_.range.first) + "-" + std::to_string(graph_.range.last) +
                     " is empty");
  resolve_nodes(I, graph_);
  check_connections(I);
  build_units(I, graph_);
  mark_reads(I);
  check_same_frame_cycles(I);
}

Engine::~Engine() = default;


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
