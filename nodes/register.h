#pragma once
namespace swg::nodes {
// Adds every built-in node type to the registry (idempotent).
void register_builtin();
}
