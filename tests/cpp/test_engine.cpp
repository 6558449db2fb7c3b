#include <algorithm>
#include <iterator>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "graph/engine.h"
#include "graph/error.h"
#include "testing_nodes.h"

using namespace swg;
using namespace swg::testing;
namespace fs = std::filesystem;

namespace {

class EngineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    register_testing_nodes();
    dir = fs::temp_directory_path() / ("swgraph-engine-" + std::to_string(::getpid()) + "-" +
                                       ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir);
  }
  void TearDown() override { fs::remove_all(dir); }

  // src -> acc (sequential) -> add(a = acc, b = src)
  static Graph chain(int last = 9, std::map<int, ParamValue> gain_keys = {}) {
    Graph g;
    g.range = {0, last};
    KeyedParam gain;
    gain.base = 1.0;
    gain.keys = gain_keys;
    g.nodes = {node("src", "TestSource"), node("acc", "TestAccumulate", {{"in", {"src", "value"}}}, {{"gain", gain}}),
               node("add", "TestAdd", {{"a", {"acc", "total"}}, {"b", {"src", "value"}}})};
    return g;
  }
  std::shared_ptr<Cache> cache(int64_t memory = 1 << 20) { return std::make_shared<Cache>(dir.string(), memory); }
  static std::vector<int> frames(int a, int b) {
    std::vector<int> f;
    for (int i = a; i <= b; ++i) f.push_back(i);
    return f;
  }
  fs::path dir;
};

TEST_F(EngineTest, ComputesSequentialValues) {
  Engine e(chain(), cache());
  // total(t) = 0 + 1 + ... + t; add = total + t
  EXPECT_EQ(number(e.value("add", "sum", 4, {})), 10.0 + 4.0);
}

TEST_F(EngineTest, WarmRunComputesNothingFromMemoryOrDisk) {
  Engine cold(chain(), cache());
  RunReport r1 = cold.run({"add"}, frames(0, 9), {});
  EXPECT_EQ(r1.nodes["acc"].computed, 10);
  RunReport r2 = cold.run({"add"}, frames(0, 9), {});
  for (auto& [name, s] : r2.nodes) EXPECT_EQ(s.computed, 0) << name;
  EXPECT_EQ(r2.nodes["add"].cached, 10);
  // A new process: only the disk.
  Engine fresh(chain(), cache());
  RunReport r3 = fresh.run({"add"}, frames(0, 9), {});
  for (auto& [name, s] : r3.nodes) EXPECT_EQ(s.computed, 0) << name;
}

TEST_F(EngineTest, ASequentialNodesMemoryOnlyOutputIsMadeAgainWithItsFrameAlone) {
  auto graph = [](bool read_back) {
    Graph g;
    g.range = {0, 9};
    KeyedParam rb;
    rb.base = read_back;
    g.nodes = {node("src", "TestSource"), node("acc", "TestAccumulateSpare", {{"in", {"src", "value"}}}, {{"read_back", rb}}),
               node("add", "TestAdd", {{"a", {"acc", "spare"}}})};
    return g;
  };
  auto disk = cache();
  Engine cold(graph(false), disk);
  cold.run({"add"}, frames(0, 9), {});
  disk->flush();
  // A new process asks for frame 7's spare: not on disk, made again from frame 6's total, which is.
  computes("TestAccumulateSpare") = 0;
  Engine fresh(graph(false), cache());
  EXPECT_EQ(number(fresh.value("acc", "spare", 7, {})), 10 * 28.0);
  EXPECT_EQ(computes("TestAccumulateSpare"), 1);
  // Reading it back at the next frame is refused, with the node and the output named.
  Engine refused(graph(true), std::make_shared<Cache>("", 1 << 20));
  try {
    refused.value("acc", "total", 3, {});
    FAIL() << "read back";
  } catch (const GraphError& e) {
    EXPECT_EQ(e.node(), "acc");
    EXPECT_EQ(e.port(), "spare");
    EXPECT_NE(std::string(e.what()).find("memory only"), std::string::npos) << e.what();
  }
}

TEST_F(EngineTest, KeyAtFrameKRecomputesOnlyFramesFromK) {
  Engine base(chain(), cache());
  base.run({"add"}, frames(0, 9), {});
  Engine edited(chain(9, {{6, 2.0}}), cache());
  RunReport r = edited.run({"add"}, frames(0, 9), {});
  EXPECT_EQ(r.nodes["src"].computed, 0);
  EXPECT_EQ(r.nodes["acc"].computed, 4);  // frames 6..9
  EXPECT_EQ(r.nodes["acc"].cached, 6);
  EXPECT_EQ(r.nodes["add"].computed, 4);
  // Identical to a cold run of the edited graph.
  fs::path other = dir.string() + "-cold";
  Engine cold(chain(9, {{6, 2.0}}), std::make_shared<Cache>(other.string(), 1 << 20));
  for (int t = 0; t <= 9; ++t)
    EXPECT_EQ(digest_of(*edited.value("add", "sum", t, {})), digest_of(*cold.value("add", "sum", t, {}))) << t;
  fs::remove_all(other);
}

TEST_F(EngineTest, AnswersDoNotDependOnJobsOrOrder) {
  Engine one(chain(30), std::make_shared<Cache>("", 1 << 20));
  RunOptions o1;
  o1.jobs = 1;
  one.run({"add"}, frames(0, 30), o1);
  Engine two(chain(30), cache());
  RunOptions o2;
  o2.jobs = 2;
  std::vector<int> reversed = frames(0, 30);
  std::reverse(reversed.begin(), reversed.end());
  two.run({"add"}, reversed, o2);
  for (int t = 0; t <= 30; ++t)
    EXPECT_EQ(digest_of(*one.value("add", "sum", t, o1)), digest_of(*two.value("add", "sum", t, o2)));
}

TEST_F(EngineTest, EarlyCutoffWhenAValueComesOutTheSame) {
  Graph g;
  g.range = {0, 0};
  g.nodes = {node("src", "TestSource"), node("add", "TestAdd", {{"a", {"src", "value"}}})};
  Engine e1(g, cache());
  e1.run({"add"}, {0}, {});
  g.nodes[0].params["scale"].base = 5.0;  // 0 * 5 is still 0
  Engine e2(g, cache());
  RunReport r = e2.run({"add"}, {0}, {});
  EXPECT_EQ(r.nodes["src"].computed, 1);
  EXPECT_EQ(r.nodes["add"].computed, 0);
}

TEST_F(EngineTest, DamagedEntryIsRecomputedNotReturned) {
  {
    Engine e(chain(), cache());
    e.run({"add"}, frames(0, 9), {});
  }
  int damaged = 0;
  for (const auto& f : fs::recursive_directory_iterator(dir / "values"))
    if (f.is_regular_file()) {
      std::ofstream(f.path(), std::ios::binary | std::ios::trunc) << "garbage";
      ++damaged;
    }
  ASSERT_GT(damaged, 0);
  Engine e(chain(), cache());
  for (int t = 0; t <= 9; ++t) EXPECT_EQ(number(e.value("add", "sum", t, {})), t * (t + 1) / 2.0 + t);
}

TEST_F(EngineTest, LeftoverTemporaryFilesAreNeverRead) {
  fs::create_directories(dir / "values" / "00");
  std::ofstream(dir / "values" / "00" / ".x.tmp-1-1.val") << "partial";
  Engine e(chain(), cache());
  e.run({"add"}, frames(0, 3), {});
  CacheStats s = cache()->stats();
  EXPECT_EQ(s.temporaries, 1);
  VerifyReport v = cache()->verify();
  EXPECT_TRUE(v.damaged.empty());
  EXPECT_EQ(cache()->stats().temporaries, 0);
}

// An action record is bound to its key: a valid record copied under another key's name is not believed (the
// value is recomputed, right), and verify calls it damaged.
TEST_F(EngineTest, AnActionRecordUnderAnotherKeysNameIsNotBelieved) {
  {
    Engine e(chain(), cache());
    e.run({"add"}, frames(0, 9), {});
  }
  cache()->flush();
  std::vector<fs::path> acts;
  for (const auto& f : fs::recursive_directory_iterator(dir / "actions"))
    if (f.is_regular_file()) acts.push_back(f.path());
  ASSERT_GE(acts.size(), 2u);
  std::sort(acts.begin(), acts.end());
  // Every record says what it is the record of; overwrite each with its neighbour's (valid, checksummed) body.
  std::vector<std::string> bodies;
  for (const auto& a : acts) {
    std::ifstream in(a, std::ios::binary);
    bodies.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  for (size_t i = 0; i < acts.size(); ++i) std::ofstream(acts[i], std::ios::binary) << bodies[(i + 1) % acts.size()];
  auto fresh = std::make_shared<Cache>(dir.string(), 1 << 20);  // nothing remembered in memory
  Engine e(chain(), fresh);
  for (int t = 0; t <= 9; ++t) EXPECT_EQ(number(e.value("add", "sum", t, {})), t * (t + 1) / 2.0 + t);
  auto again = std::make_shared<Cache>(dir.string(), 1 << 20);
  // The run above rewrote the records it recomputed; swap two again and verify finds both.
  std::vector<std::string> now;
  for (size_t i = 0; i < 2; ++i) {
    std::ifstream in(acts[i], std::ios::binary);
    now.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::ofstream(acts[0], std::ios::binary) << now[1];
  std::ofstream(acts[1], std::ios::binary) << now[0];
  VerifyReport v = again->verify();
  EXPECT_EQ(v.damaged.size(), 2u);
}

// verify and stats look at the cache's own layout only: a user's files in or beside the folder stay.
TEST_F(EngineTest, VerifyNeverTouchesFilesThatAreNotTheCaches) {
  {
    Engine e(chain(), cache());
    e.run({"add"}, frames(0, 3), {});
  }
  cache()->flush();
  const std::vector<fs::path> mine = {dir / "renders" / "shot.0001.exr", dir / "notes.val", dir / "take.act",
                                      dir / "values" / "shot.exr", dir / "values" / "ab" / "shot.0001.exr",
                                      dir / "actions" / "zz" / "0123.act", dir / "renders" / ".shot.tmp-1-1.exr"};
  for (const auto& p : mine) {
    fs::create_directories(p.parent_path());
    std::ofstream(p) << "a user's file";
  }
  const CacheStats before = cache()->stats();
  VerifyReport v = cache()->verify();
  EXPECT_TRUE(v.damaged.empty());
  EXPECT_TRUE(v.temporaries.empty());
  for (const auto& p : mine) EXPECT_TRUE(fs::exists(p)) << p;
  EXPECT_EQ(cache()->stats().values, before.values);
  EXPECT_EQ(before.temporaries, 0);
}

// The disk writes run behind the computation: a value is found the moment it was put, even with no
// memory to keep it in, and it is on disk, readable by another cache, once flush() returns.
TEST_F(EngineTest, AValueIsFoundWhileItsWriteWaitsAndOnDiskAfterFlush) {
  auto c = std::make_shared<Cache>(dir.string(), 0);  // remembers nothing: only the queue or the disk
  std::vector<Digest> digests;
  for (int i = 0; i < 8; ++i) {
    Image im(512, 256, Box{0, 0, 512, 256}, {"R", "G", "B", "A"});
    for (size_t k = 0; k < im.pixels.size(); ++k) im.pixels[k] = float((k * 7919 + size_t(i)) % 1013) / 1013.0f;
    auto v = std::make_shared<const Value>(std::move(im));
    digests.push_back(digest_of(*v));
    c->put_value(digests.back(), v);
    ValuePtr back = c->get_value(digests.back());
    ASSERT_TRUE(back);
    EXPECT_TRUE(digest_of(*back) == digests.back());
  }
  c->flush();
  Cache other(dir.string(), 1 << 20);
  for (const Digest& d : digests) {
    ValuePtr back = other.get_value(d);
    ASSERT_TRUE(back);
    EXPECT_TRUE(digest_of(*back) == d);
  }
}

// OpenEXR sorts channels by name and OpenImageIO reads layers back in its own order: an image whose
// channels are in neither order (Track's templates: L0.R ... L1.B, then W) comes back as it was.
TEST_F(EngineTest, AnImageReadsBackFromDiskInItsOwnChannelOrder) {
  const std::vector<std::vector<std::string>> layouts = {
      {"L0.R", "L0.G", "L0.B", "L1.R", "L1.G", "L1.B", "W"}, {"Z", "A", "B", "G", "R"}, {"n"}, {"u", "v", "A"}};
  std::vector<Digest> digests;
  {
    Cache c(dir.string(), 0);
    for (const auto& names : layouts) {
      Image im(9, 5, Box{1, 0, 8, 5}, names);
      for (size_t k = 0; k < im.pixels.size(); ++k) im.pixels[k] = float(k % names.size()) + 0.01f * float(k);
      auto v = std::make_shared<const Value>(std::move(im));
      digests.push_back(digest_of(*v));
      c.put_value(digests.back(), v);
    }
    c.flush();
  }
  Cache other(dir.string(), 1 << 20);
  for (size_t i = 0; i < layouts.size(); ++i) {
    ValuePtr back = other.get_value(digests[i]);
    ASSERT_TRUE(back) << "layout " << i;
    EXPECT_EQ(std::get<Image>(*back).channels, layouts[i]);
    EXPECT_TRUE(digest_of(*back) == digests[i]);
  }
  EXPECT_TRUE(Cache(dir.string(), 1 << 20).verify().damaged.empty());
}

TEST_F(EngineTest, AWriteThatFailsIsReportedByFlushAndTheValueStaysUsable) {
  auto c = cache();
  auto v = std::make_shared<const Value>(Floats{1, 2, 3});
  const Digest d = digest_of(*v);
  fs::create_directories(dir / "values");
  std::ofstream(dir / "values" / d.hex().substr(0, 2)) << "a file where its folder should be";
  c->put_value(d, v);
  try {
    c->flush();
    FAIL() << "no error";
  } catch (const GraphError& e) {
    EXPECT_NE(std::string(e.what()).find(d.hex().substr(0, 2)), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(c->flush());  // reported once
  ValuePtr back = c->get_value(d);
  ASSERT_TRUE(back);
  EXPECT_EQ(std::get<Floats>(*back), (Floats{1, 2, 3}));
}

TEST_F(EngineTest, ARunReportsAFailedCacheWriteAtItsEnd) {
  auto c = cache();
  fs::remove_all(dir / "values");
  std::ofstream(dir / "values") << "a file where the values folder should be";
  try {
    Engine e(chain(3), c);
    e.run({"add"}, frames(0, 3), {});
    FAIL() << "no error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("cannot write"), std::string::npos) << e.what();
  }
}

TEST_F(EngineTest, CoupledGroupIteratesToItsFixedPoint) {
  Graph g;
  g.range = {0, 2};
  KeyedParam three;
  three.base = 3.0;
  g.nodes = {node("ta", "TestSource", {}, {{"bias", three}}), node("tb", "TestSource"),
             node("a", "TestRelax", {{"target", {"ta", "value"}}, {"other", {"b", "out"}}}),
             node("b", "TestRelax", {{"target", {"tb", "value"}}, {"other", {"a", "out"}}})};
  g.groups = {CoupledGroup{{"a", "b"}, 100, 1e-12}};
  Engine e(g, cache());
  RunReport r = e.run({"b"}, {2}, {});
  double ta = 2 + 3, tb = 2;
  EXPECT_NEAR(number(e.value("a", "out", 2, {})), (2 * ta + tb) / 3, 1e-9);
  EXPECT_NEAR(number(e.value("b", "out", 2, {})), (ta + 2 * tb) / 3, 1e-9);
  ASSERT_EQ(r.iterations["a+b"].count(2), 1u);
  EXPECT_LT(r.iterations["a+b"][2], 100);  // stopped on convergence, not the cap
  EXPECT_GT(r.iterations["a+b"][2], 5);
}

TEST_F(EngineTest, AGroupRewiredInsideIsComputedAgainNotReadFromTheCache) {
  // b reads a, then c: the same members, parameters and outside inputs, so only the wiring tells the two apart.
  auto graph = [](const std::string& b_reads) {
    Graph g;
    g.range = {0, 0};
    KeyedParam one, five;
    one.base = 1.0;
    five.base = 5.0;
    g.nodes = {node("ta", "TestSource", {}, {{"bias", one}}), node("tc", "TestSource", {}, {{"bias", five}}),
               node("a", "TestRelax", {{"target", {"ta", "value"}}}),
               node("c", "TestRelax", {{"target", {"tc", "value"}}}),
               node("b", "TestRelax", {{"target", {"ta", "value"}}, {"other", {b_reads, "out"}}})};
    g.groups = {CoupledGroup{{"a", "c", "b"}, 2, 0.0}};
    return g;
  };
  const double from_a = number(Engine(graph("a"), cache()).value("b", "out", 0, {}));
  const double from_c = number(Engine(graph("c"), cache()).value("b", "out", 0, {}));  // the same cache
  EXPECT_DOUBLE_EQ(from_a, 1.0);
  EXPECT_DOUBLE_EQ(from_c, 3.0);
}

TEST_F(EngineTest, CoupledGroupStopsAfterNIterations) {
  Graph g;
  g.range = {0, 0};
  KeyedParam one;
  one.base = 1.0;
  g.nodes = {node("ta", "TestSource", {}, {{"bias", one}}), node("tb", "TestSource"),
             node("a", "TestRelax", {{"target", {"ta", "value"}}, {"other", {"b", "out"}}}),
             node("b", "TestRelax", {{"target", {"tb", "value"}}, {"other", {"a", "out"}}})};
  g.groups = {CoupledGroup{{"a", "b"}, 2, 0.0}};
  Engine e(g, std::make_shared<Cache>("", 1 << 20));
  RunReport r = e.run({"b"}, {0}, {});
  // pass 1: a = 1, b = 0.5; pass 2: a = (1 + 0.5) / 2 = 0.75, b = (0 + 0.75) / 2
  EXPECT_EQ(r.iterations["a+b"][0], 2);
  EXPECT_DOUBLE_EQ(number(e.value("b", "out", 0, {})), 0.375);
}

// A coupled group's first pass of two or more is read only by the group's members: an output none of them
// reads is not wanted there (and may be left out); every later pass, which can be the last, wants all.
TEST_F(EngineTest, ACoupledGroupsFirstPassWantsOnlyWhatTheGroupReads) {
  auto graph_with = [](const std::string& a_type, int iterations, double tolerance, bool b_reads_spare) {
    Graph g;
    g.range = {0, 2};
    KeyedParam three;
    three.base = 3.0;
    g.nodes = {node("ta", "TestSource", {}, {{"bias", three}}), node("tb", "TestSource"),
               node("a", a_type, {{"target", {"ta", "value"}}, {"other", {"b", "out"}}}),
               node("b", "TestRelax", {{"target", {"tb", "value"}}, {"other", {"a", b_reads_spare ? "spare" : "out"}}}),
               node("after", "TestAdd", {{"a", {"a", "out"}}, {"b", {"a", b_reads_spare ? "out" : "spare"}}})};
    g.groups = {CoupledGroup{{"a", "b"}, iterations, tolerance}};
    return g;
  };
  for (auto [iterations, tolerance] : {std::pair{2, 0.0}, std::pair{100, 1e-12}}) {
    computes("TestRelaxSpare left out") = 0;
    computes("TestRelaxSpare before a later pass") = 0;
    Engine e(graph_with("TestRelaxSpare", iterations, tolerance, false), std::make_shared<Cache>("", 1 << 20));
    RunReport r = e.run({"after"}, {0, 1, 2}, {});
    EXPECT_EQ(computes("TestRelaxSpare left out").load(), 3);  // once a frame: the first pass
    EXPECT_EQ(computes("TestRelaxSpare before a later pass").load(), 3);
    for (int t = 0; t <= 2; ++t) {
      const double out = number(e.value("a", "out", t, {}));
      EXPECT_DOUBLE_EQ(number(e.value("a", "spare", t, {})), out + 10);  // the last pass's
      EXPECT_DOUBLE_EQ(number(e.value("after", "sum", t, {})), 2 * out + 10);
    }
    // The passes and results are those of the same group whose node always makes every output (the
    // convergence test compares what both passes made).
    Graph plain = graph_with("TestRelax", iterations, tolerance, false);
    plain.nodes.pop_back();  // TestRelax has no spare
    Engine ep(plain, std::make_shared<Cache>("", 1 << 20));
    RunReport rp = ep.run({"b"}, {0, 1, 2}, {});
    for (int t = 0; t <= 2; ++t) {
      EXPECT_EQ(r.iterations["a+b"][t], rp.iterations["a+b"][t]);
      EXPECT_DOUBLE_EQ(number(e.value("b", "out", t, {})), number(ep.value("b", "out", t, {})));
    }
  }
  // Read inside the group, spare is wanted on every pass (the first is still followed by another).
  computes("TestRelaxSpare left out") = 0;
  computes("TestRelaxSpare before a later pass") = 0;
  Engine e(graph_with("TestRelaxSpare", 2, 0.0, true), std::make_shared<Cache>("", 1 << 20));
  e.run({"after"}, {0, 1, 2}, {});
  EXPECT_EQ(computes("TestRelaxSpare left out").load(), 0);
  EXPECT_EQ(computes("TestRelaxSpare before a later pass").load(), 3);
  // With one pass, everything is wanted and no pass follows.
  computes("TestRelaxSpare before a later pass") = 0;
  Graph single = graph_with("TestRelaxSpare", 1, 0.0, false);
  Engine e1(single, std::make_shared<Cache>("", 1 << 20));
  e1.run({"after"}, {0}, {});
  EXPECT_EQ(computes("TestRelaxSpare left out").load(), 0);
  EXPECT_EQ(computes("TestRelaxSpare before a later pass").load(), 0);
}

TEST_F(EngineTest, ANodeSeesItsOwnPreviousPassOverTheSameFrameOnly) {
  Graph g;
  g.range = {0, 1};
  g.nodes = {node("tb", "TestSource"), node("count", "TestCountPasses", {{"other", {"b", "out"}}}),
             node("b", "TestRelax", {{"target", {"tb", "value"}}, {"other", {"count", "out"}}}),
             node("alone", "TestCountPasses")};
  g.groups = {CoupledGroup{{"count", "b"}, 3, 0.0}};
  Engine e(g, std::make_shared<Cache>("", 1 << 20));
  e.run({"b", "alone"}, {0, 1}, {});
  EXPECT_EQ(number(e.value("count", "out", 0, {})), 3.0);  // null on the first pass, then each pass's own
  EXPECT_EQ(number(e.value("count", "out", 1, {})), 3.0);  // nothing carried from frame 0's passes
  EXPECT_EQ(number(e.value("alone", "out", 0, {})), 1.0);  // outside a group: always null
}

TEST_F(EngineTest, CycleOutsideAGroupIsAnError) {
  Graph g;
  g.range = {0, 0};
  g.nodes = {node("ta", "TestSource"), node("a", "TestRelax", {{"target", {"ta", "value"}}, {"other", {"b", "out"}}}),
             node("b", "TestRelax", {{"target", {"ta", "value"}}, {"other", {"a", "out"}}})};
  try {
    Engine e(g, cache());
    FAIL() << "no error";
  } catch (const GraphError& err) {
    EXPECT_NE(std::string(err.message()).find("cycle outside a declared coupled group"), std::string::npos);
    EXPECT_FALSE(err.node().empty());
    EXPECT_EQ(err.port(), "other");
  }
}

TEST_F(EngineTest, ConnectionTypesAreCheckedWhenBuilt) {
  Graph g;
  g.range = {0, 0};
  g.nodes = {node("src", "TestSource"), node("add", "TestAdd", {{"a", {"src", "nope"}}})};
  try {
    Engine e(g, cache());
    FAIL() << "no error";
  } catch (const GraphError& err) {
    EXPECT_EQ(err.node(), "add");
    EXPECT_EQ(err.port(), "a");
  }
}

TEST_F(EngineTest, UnknownTypeSuggestsTheNearestName) {
  Graph g;
  g.range = {0, 0};
  g.nodes = {node("src", "TestSorce")};
  try {
    Engine e(g, cache());
    FAIL() << "no error";
  } catch (const GraphError& err) {
    EXPECT_NE(std::string(err.message()).find("did you mean 'TestSource'"), std::string::npos) << err.message();
  }
}

TEST_F(EngineTest, FramesOutsideTheRangeAreRefused) {
  Engine e(chain(), cache());
  EXPECT_THROW(e.run({"add"}, {10}, {}), GraphError);
}

TEST_F(EngineTest, OffsetConnectionsReadOtherFramesAndAreAbsentOutsideTheRange) {
  Graph g;
  g.range = {0, 5};
  g.nodes = {node("src", "TestSource"), node("add", "TestAdd", {{"a", {"src", "value"}}, {"b", {"src", "value", -1}}})};
  Engine e(g, cache());
  EXPECT_EQ(number(e.value("add", "sum", 3, {})), 3.0 + 2.0);
  EXPECT_EQ(number(e.value("add", "sum", 0, {})), 0.0);  // frame -1 does not exist: b is absent
}

TEST_F(EngineTest, ExplainNamesTheParameterKey) {
  RunOptions o;
  o.explain = true;
  o.history = (dir / "history" / "g.txt").string();
  Engine base(chain(), cache());
  base.run({"add"}, frames(0, 9), o);
  Engine edited(chain(9, {{7, 3.0}}), cache());
  RunReport r = edited.run({"add"}, frames(0, 9), o);
  ASSERT_FALSE(r.explanations.empty());
  bool found = false;
  for (const auto& line : r.explanations)
    if (line.rfind("acc @7:", 0) == 0) {
      found = true;
      EXPECT_NE(line.find("parameter gain = 3 (key at frame 7)"), std::string::npos) << line;
    }
  EXPECT_TRUE(found);
}

}  // namespace
