// A graph as the engine sees it: node instances, connections, coupled groups
// and the frame range. Built by the Python layer from a graph file or the API;
// Engine validates it on construction.
#pragma once
#include <map>
#include <string>
#include <vector>

#include "node.h"
#include "param.h"

namespace swg {

struct Connection {
  std::string node, output;
  int offset = 0;  // frame offset: node.output at t + offset feeds this input at t
};

struct NodeInstance {
  std::string name, type;
  std::map<std::string, KeyedParam> params;  // only those set; the rest take their defaults
  std::map<std::string, Connection> inputs;
};

// Nodes whose same-frame connections form a loop (Track with RegisterBG),
// evaluated together per frame: members run in order, an input from a later
// member reads that member's previous iteration (nothing on the first), and
// the loop stops when no output changes by more than `tolerance` or after
// `iterations` passes.
struct CoupledGroup {
  std::vector<std::string> members;
  int iterations = 3;
  double tolerance = 0.0;
};

struct Graph {
  FrameRange range;
  std::vector<NodeInstance> nodes;
  std::vector<CoupledGroup> groups;
  std::string base_dir;  // relative paths resolve against this (the graph file's folder)
};

}  // namespace swg
