// Cache keys from labelled ingredients, --explain's account of what changed, and the history a later run explains from.
#include "engine_run.h"

namespace fs = std::filesystem;

namespace swg {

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


std::vector<Ingredient> Run::ingredients(Task* t) {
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

Digest Run::key_of(const std::vector<Ingredient>& ing) {
  Hasher h;
  h.str("swgraph-unit-key 1");
  for (const auto& i : ing) h.str(i.label).digest(i.digest);
  return h.finish();
}

void Run::explain(Task* t, const std::vector<Ingredient>& ing) {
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

void Run::save_history() {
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

}  // namespace swg
