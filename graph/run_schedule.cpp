// The scheduler: each task keyed, looked up or computed, on `jobs` threads in dependency order, and counted for the run's report.
#include "engine_run.h"

namespace fs = std::filesystem;

namespace swg {

bool Run::process(Task* t) {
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

void Run::recount_as_computed(Task* t) {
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

void Run::count(Task* t, bool cached) {
  std::lock_guard<std::mutex> lock(report_mutex);
  for (int n : I.units[t->unit].members) {
    const NodeInfo& info = I.nodes[n];
    auto& s = report.nodes[info.inst->name];
    (cached ? s.cached : s.computed) += int64_t(info.type->spec().outputs.size());
    (cached ? s.frames_cached : s.frames_computed).insert(t->frame);
  }
  t->counted = true;
  t->counted_cached = cached;
}

void Run::execute() {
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

}  // namespace swg
