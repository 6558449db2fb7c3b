// Values: fetched from memory or disk (or made again), kept on disk or in memory only, and computed: one node, or a coupled group's passes.
#include "engine_run.h"

namespace fs = std::filesystem;

namespace swg {

ValuePtr Run::fetch(Task* t, int output) {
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

bool Run::kept(Task* t) {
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

void Run::store(Task* t, const std::vector<ValuePtr>& values, const Digest& key) {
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

std::vector<ValuePtr> Run::compute(Task* t) {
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

}  // namespace swg
