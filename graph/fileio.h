// File writing shared by the cache and the nodes: temporary names that are
// renamed into place, and OpenImageIO specs that keep an image's windows.
#pragma once
#include <string>

#include <OpenImageIO/imageio.h>

#include "value.h"

namespace swg {

// A hidden sibling of `path` (".name.tmp-PID-N.ext"), unique in this process.
// The extension is kept: OpenImageIO picks the writer from it.
std::string temporary_name(const std::string& path);
bool is_temporary_name(const std::string& filename);
// The process that made a temporary file (0 if the name is not one).
long temporary_owner(const std::string& filename);

// An ImageSpec for writing `im` as `type`: data and display windows, channel
// names, alpha and Z channels, and no timestamp (the same image, the same bytes).
OIIO::ImageSpec image_spec(const Image& im, OIIO::TypeDesc type);

// Content digest of a file (null if it cannot be read), remembered per
// (path, size, mtime) so a movie is hashed once per process, not once per frame.
Digest file_digest(const std::string& path);

}  // namespace swg
