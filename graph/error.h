// Errors that name where: the node, the port or parameter, and the frame.
// The Python layer adds the graph file and line from the node's name.
#pragma once
#include <stdexcept>
#include <string>

namespace swg {

class GraphError : public std::runtime_error {
 public:
  static constexpr int kNoFrame = -2147483647;
  GraphError(std::string message, std::string node = {}, std::string port = {}, int frame = kNoFrame)
      : std::runtime_error(one_line(message)), message_(one_line(std::move(message))), node_(std::move(node)),
        port_(std::move(port)), frame_(frame) {}
  const std::string& message() const { return message_; }
  const std::string& node() const { return node_; }
  const std::string& port() const { return port_; }  // an input, output or parameter name
  int frame() const { return frame_; }
  bool has_frame() const { return frame_ != kNoFrame; }
  // An error is one line: a library's message can span several (a codec's, OpenImageIO's).
  static std::string one_line(std::string s) {
    for (char& c : s)
      if (c == '\n' || c == '\r') c = ' ';
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s;
  }

 private:
  std::string message_, node_, port_;
  int frame_;
};

// A value asked for from the cache alone (RunOptions::cached_only) that the cache does not hold.
class NotComputed : public GraphError {
 public:
  using GraphError::GraphError;
};

}  // namespace swg
