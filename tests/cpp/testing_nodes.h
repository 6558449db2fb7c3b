// Node types for engine tests only (never registered by the library).
#pragma once
#include <atomic>
#include <memory>

#include "graph/engine.h"
#include "graph/error.h"

namespace swg::testing {

// Counts computes so tests can check the caching rules directly.
inline std::atomic<int>& computes(const std::string& type) {
  static std::map<std::string, std::atomic<int>> m;
  static std::mutex mx;
  std::lock_guard<std::mutex> lock(mx);
  return m[type];
}

// Source: value = frame * scale + bias.
class TestSource : public NodeType {
 public:
  TestSource() {
    spec_.type = "TestSource";
    spec_.outputs = {{"value", ValueType::Number, ""}};
    spec_.params = {{"scale", ParamType::Float, 1.0, ""}, {"bias", ParamType::Float, 0.0, ""}};
  }
  const NodeSpec& spec() const override { return spec_; }
  Outputs compute(const ComputeContext& c) const override {
    ++computes(spec_.type);
    double v = c.frame() * c.params().number("scale") + c.params().number("bias");
    return {{"value", std::make_shared<const Value>(v)}};
  }
  NodeSpec spec_;
};

// Sequential accumulator: total(t) = total(t-1) + in(t) * gain.
class TestAccumulate : public NodeType {
 public:
  TestAccumulate() {
    spec_.type = "TestAccumulate";
    spec_.sequential = true;
    spec_.inputs = {{"in", ValueType::Number, ""}};
    spec_.outputs = {{"total", ValueType::Number, ""}};
    spec_.params = {{"gain", ParamType::Float, 1.0, ""}};
  }
  const NodeSpec& spec() const override { return spec_; }
  Outputs compute(const ComputeContext& c) const override {
    ++computes(spec_.type);
    ValuePtr prev = c.previous("total");
    double total = prev ? std::get<double>(*prev) : 0.0;
    total += std::get<double>(*c.input("in")) * c.params().number("gain");
    return {{"total", std::make_shared<const Value>(total)}};
  }
  NodeSpec spec_;
};

// Sum of two numbers, the second optional.
class TestAdd : public NodeType {
 public:
  TestAdd() {
    spec_.type = "TestAdd";
    spec_.inputs = {{"a", ValueType::Number, ""}, {"b", ValueType::Number, "", true}};
    spec_.outputs = {{"sum", ValueType::Number, ""}};
  }
  const NodeSpec& spec() const override { return spec_; }
  Outputs compute(const ComputeContext& c) const override {
    ++computes(spec_.type);
    ValuePtr b = c.input("b");
    double s = std::get<double>(*c.input("a")) + (b ? std::get<double>(*b) : 0.0);
    return {{"sum", std::make_shared<const Value>(s)}};
  }
  NodeSpec spec_;
};

// Coupled-loop half: out = (target + other) / 2, other absent on the first pass.
// Two of these converge to x = target_a + ... geometrically, like an alternating solve.
class TestRelax : public NodeType {
 public:
  TestRelax() {
    spec_.type = "TestRelax";
    spec_.inputs = {{"target", ValueType::Number, ""}, {"other", ValueType::Number, "", true}};
    spec_.outputs = {{"out", ValueType::Number, ""}};
  }
  const NodeSpec& spec() const override { return spec_; }
  Outputs compute(const ComputeContext& c) const override {
    ++computes(spec_.type);
    ValuePtr o = c.input("other");
    double t = std::get<double>(*c.input("target"));
    double v = o ? 0.5 * (t + std::get<double>(*o)) : t;
    return {{"out", std::make_shared<const Value>(v)}};
  }
  NodeSpec spec_;
};

// out = 1 + its own output from the group's previous pass over this frame (1 on the first pass): counts
// the passes, and shows what previous_pass hands a node.
class TestCountPasses : public NodeType {
 public:
  TestCountPasses() {
    spec_.type = "TestCountPasses";
    spec_.inputs = {{"other", ValueType::Number, "", true}};
    spec_.outputs = {{"out", ValueType::Number, ""}};
  }
  const NodeSpec& spec() const override { return spec_; }
  Outputs compute(const ComputeContext& c) const override {
    (void)c.input("other");
    ValuePtr before = c.previous_pass("out");
    return {{"out", std::make_shared<const Value>(before ? std::get<double>(*before) + 1 : 1.0)}};
  }
  NodeSpec spec_;
};

// TestRelax with a second output, spare = out + 10, made only where it is wanted (counting the computes
// that left it out): the engine's rule for a coupled group's first pass.
class TestRelaxSpare : public NodeType {
 public:
  TestRelaxSpare() {
    spec_.type = "TestRelaxSpare";
    spec_.inputs = {{"target", ValueType::Number, ""}, {"other", ValueType::Number, "", true}};
    spec_.outputs = {{"out", ValueType::Number, ""}, {"spare", ValueType::Number, ""}};
  }
  const NodeSpec& spec() const override { return spec_; }
  Outputs compute(const ComputeContext& c) const override {
    ValuePtr o = c.input("other");
    double t = std::get<double>(*c.input("target"));
    double v = o ? 0.5 * (t + std::get<double>(*o)) : t;
    Outputs out{{"out", std::make_shared<const Value>(v)}};
    if (c.wanted("spare")) out["spare"] = std::make_shared<const Value>(v + 10);
    else ++computes("TestRelaxSpare left out");
    if (c.later_pass_follows()) ++computes("TestRelaxSpare before a later pass");
    return out;
  }
  NodeSpec spec_;
};

// TestAccumulate with a second output kept in memory only, spare = 10 x total; with read_back, it reads its
// spare at the frame before too (which the engine refuses: the next frame's state is on disk).
class TestAccumulateSpare : public NodeType {
 public:
  TestAccumulateSpare() {
    spec_.type = "TestAccumulateSpare";
    spec_.sequential = true;
    spec_.inputs = {{"in", ValueType::Number, ""}};
    spec_.outputs = {{"total", ValueType::Number, ""}, {"spare", ValueType::Number, ""}};
    spec_.outputs[1].memory_only = true;
    spec_.params = {{"read_back", ParamType::Bool, false, ""}};
  }
  const NodeSpec& spec() const override { return spec_; }
  Outputs compute(const ComputeContext& c) const override {
    ++computes(spec_.type);
    if (c.params().boolean("read_back")) (void)c.previous("spare");
    ValuePtr prev = c.previous("total");
    const double total = (prev ? std::get<double>(*prev) : 0.0) + std::get<double>(*c.input("in"));
    return {{"total", std::make_shared<const Value>(total)}, {"spare", std::make_shared<const Value>(10 * total)}};
  }
  NodeSpec spec_;
};

inline void register_testing_nodes() {
  static bool once = [] {
    Registry::instance().add(std::make_shared<TestSource>());
    Registry::instance().add(std::make_shared<TestAccumulate>());
    Registry::instance().add(std::make_shared<TestAdd>());
    Registry::instance().add(std::make_shared<TestRelax>());
    Registry::instance().add(std::make_shared<TestCountPasses>());
    Registry::instance().add(std::make_shared<TestRelaxSpare>());
    Registry::instance().add(std::make_shared<TestAccumulateSpare>());
    return true;
  }();
  (void)once;
}

inline NodeInstance node(std::string name, std::string type, std::map<std::string, Connection> inputs = {},
                         std::map<std::string, KeyedParam> params = {}) {
  NodeInstance n;
  n.name = std::move(name);
  n.type = std::move(type);
  n.inputs = std::move(inputs);
  n.params = std::move(params);
  return n;
}

inline double number(const ValuePtr& v) { return std::get<double>(*v); }

}  // namespace swg::testing
