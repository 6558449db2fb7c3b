// The node contract: a node type declares its ports and parameters in one
// place (NodeSpec), the (input, frame) pairs it needs at frame t, and a pure
// compute. Everything else (the Python API, the graph-file schema,
// `swgraph nodes`) is generated from the declaration.
#pragma once
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "hash.h"
#include "param.h"
#include "value.h"

namespace swg {

struct PortSpec {
  std::string name;
  ValueType type;
  std::string doc;
  bool optional = false;  // inputs only: may be left unconnected
  // Outputs only: kept in memory, never on disk, even where a node reads it: cheaper to make again with the
  // node's other outputs than its bytes are worth on disk.
  bool memory_only = false;
};

struct NodeSpec {
  std::string type;
  std::string doc;
  int version = 1;  // bump when the algorithm's results change: it is in every cache key
  std::vector<PortSpec> inputs, outputs;
  std::vector<ParamSpec> params;
  bool sequential = false;  // compute(t) sees its own outputs at t-1, so frames run in order
  bool sink = false;        // writes files: a cached result counts only while still_valid()
  // Keep values on disk as well as in memory. Off for nodes cheaper to
  // recompute than to load (a procedural source, a Read of a file that is its
  // own cache): their keys are still recorded, so a warm run stays warm.
  bool disk_cache = true;
  // Its result depends on the frame only through its inputs and parameters (the frame number is for its
  // errors): a frame whose ingredients are another frame's has that frame's key, so a still held over a clip
  // is computed once. Off where compute() reads the frame (a source, a camera path, a restart frame).
  bool frame_free = false;
  // A sequential node whose every frame is cheap to compute again from the frame before but large to keep (a
  // growing mosaic): its images go to disk at every checkpoint_every-th frame and the range's last only; a frame
  // between is computed again, forward from the latest one kept (0: every frame on disk).
  int checkpoint_every = 0;

  const PortSpec* input(const std::string& name) const;
  const PortSpec* output(const std::string& name) const;
  const ParamSpec* param(const std::string& name) const;
  // Declares the values an Int or Float parameter takes (the engine refuses others, with file and line).
  enum class Bound { Closed, Open };  // Open: the bound itself is outside
  void range(const std::string& name, double min, double max, Bound lower = Bound::Closed,
             Bound upper = Bound::Closed);
  // More than min (a sigma, a size, a weight that divides): range(name, min, inf, Open).
  void above(const std::string& name, double min) {
    range(name, min, std::numeric_limits<double>::infinity(), Bound::Open);
  }
  // min or more: range(name, min, inf).
  void at_least(const std::string& name, double min) { range(name, min, std::numeric_limits<double>::infinity()); }
  int output_index(const std::string& name) const;
};

struct FrameRange {
  int first = 0, last = 0;
  bool contains(int t) const { return t >= first && t <= last; }
  int clamp(int t) const { return t < first ? first : (t > last ? last : t); }
};

struct FrameNeed {
  std::string input;
  int frame;
};

// What a node's compute sees: its parameters at frame t and the values of the
// inputs it declared it needs. Missing values are null (an unconnected
// optional input, or a coupled-group input on its first iteration).
class ComputeContext {
 public:
  using Fetch = std::function<ValuePtr(const std::string& input, int frame)>;
  using Previous = std::function<ValuePtr(const std::string& output)>;
  using Wanted = std::function<bool(const std::string& output)>;
  // later_pass_follows, wanted: see below (a coupled group's first pass of two or more; null: every output).
  ComputeContext(int frame, const Params& params, const std::string& base_dir, Fetch fetch, Previous previous,
                 Previous previous_pass = nullptr, bool later_pass_follows = false, Wanted read_in_group = nullptr)
      : frame_(frame), params_(params), base_dir_(base_dir), fetch_(std::move(fetch)),
        previous_(std::move(previous)), previous_pass_(std::move(previous_pass)),
        later_pass_follows_(later_pass_follows), read_in_group_(std::move(read_in_group)) {}
  int frame() const { return frame_; }
  const Params& params() const { return params_; }
  // Directory relative paths are resolved against (the graph file's).
  const std::string& base_dir() const { return base_dir_; }
  ValuePtr input(const std::string& name) const { return fetch_(name, frame_); }
  ValuePtr input(const std::string& name, int frame) const { return fetch_(name, frame); }
  // Sequential nodes: this node's own output at frame t-1 (null at the first frame).
  ValuePtr previous(const std::string& output) const { return previous_(output); }
  // In a coupled group, this node's own output from the group's previous pass over this frame: where a
  // later pass may start from (null on the first pass and outside a group).
  ValuePtr previous_pass(const std::string& output) const { return previous_pass_ ? previous_pass_(output) : nullptr; }
  // Whether this is a coupled group's pass that cannot be its last (the first of two or more: no
  // convergence test follows it), so that a later pass over the frame follows it for certain.
  bool later_pass_follows() const { return later_pass_follows_; }
  // Whether anything can read this output of this compute: false only on such a pass, for an output no
  // member of the group reads at this frame. The node may leave it out of its outputs (its previous_pass
  // then hands back null for it), and save the work.
  bool wanted(const std::string& output) const {
    return !later_pass_follows_ || !read_in_group_ || read_in_group_(output);
  }
  // Throws if absent or not an image. The reference stays valid for the whole compute.
  const Image& image(const std::string& name) const;

 private:
  mutable std::vector<ValuePtr> held_;  // keeps values image() handed out alive
  int frame_;
  const Params& params_;
  const std::string& base_dir_;
  Fetch fetch_;
  Previous previous_;
  Previous previous_pass_;
  bool later_pass_follows_;
  Wanted read_in_group_;
};

using Outputs = std::map<std::string, ValuePtr>;

class NodeType {
 public:
  virtual ~NodeType() = default;
  virtual const NodeSpec& spec() const = 0;
  // The (input, frame) pairs needed for frame t. Default: each connected input at t.
  virtual std::vector<FrameNeed> needs(int t, const Params& params, const std::vector<std::string>& connected) const;
  // Anything besides parameters and inputs the result depends on (a file's
  // content for Read, an output path for Write). Throws GraphError when it
  // cannot (a missing input file).
  virtual void fingerprint(int /*t*/, const Params& /*params*/, const std::string& /*base_dir*/,
                           Hasher& /*h*/) const {}
  virtual Outputs compute(const ComputeContext& ctx) const = 0;
  // Sinks: is what the cached run wrote still in place?
  virtual bool still_valid(const Outputs& /*cached*/) const { return true; }
  // Python-implemented types need the GIL: the evaluator must not hold it.
  virtual bool is_python() const { return false; }
};

// The usual shape of a node type: its declaration filled in by the constructor.
class DeclaredNode : public NodeType {
 public:
  const NodeSpec& spec() const override { return spec_; }

 protected:
  NodeSpec spec_;
  using Bound = NodeSpec::Bound;
};

class Registry {
 public:
  static Registry& instance();
  void add(std::shared_ptr<const NodeType> type);  // replaces a type of the same name
  const NodeType* find(const std::string& name) const;
  std::vector<std::string> names() const;

 private:
  std::map<std::string, std::shared_ptr<const NodeType>> types_;
};

// " (did you mean 'x'?)" for the candidate closest to name, or "" if none is close.
std::string suggest(const std::string& name, const std::vector<std::string>& candidates);

// Resolve a path relative to a base directory (absolute paths pass through).
std::string resolve_path(const std::string& base_dir, const std::string& path);

}  // namespace swg
