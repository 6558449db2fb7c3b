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
      : std::runtime_error(message), message_(std::move(message)), node_(std::move(node)),
        port_(std::move(port)), frame_(frame) {}
  const std::string& message() const { return message_; }
  const std::string& node() const { return node_; }
  const std::string& port() const { return port_; }  // an input, output or parameter name
  int frame() const { return frame_; }
  bool has_frame() const { return frame_ != kNoFrame; }

 private:
  std::string message_, node_, port_;
  int frame_;
};

}  // namespace swg
