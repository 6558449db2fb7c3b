// File writing shared by the cache and the nodes: temporary names that are
// renamed into place, and OpenImageIO specs that keep an image's windows.
#pragma once
#include <string>
#include <vector>

#include <OpenImageIO/imageio.h>

#include "value.h"

namespace swg {

// A hidden sibling of `path` (".name.tmp-PID-N.ext"), unique in this process.
// The extension is kept: OpenImageIO picks the writer from it.
std::string temporary_name(const std::string& path);
bool is_temporary_name(const std::string& filename);
// The process that made a temporary file (0 if the name is not one).
long temporary_owner(const std::string& filename);
// Removes the temporary files in `folder` whose process is gone (a killed run's); returns how many.
int remove_stale_temporaries(const std::string& folder);

// An ImageSpec for writing `im` as `type`: data and display windows, channel
// names, alpha and Z channels, and no timestamp (the same image, the same bytes).
OIIO::ImageSpec image_spec(const Image& im, OIIO::TypeDesc type);

// Why OpenImageIO writes no image format under this file name ("" where it does): its extension has none.
std::string image_format_problem(const std::string& path);

// Writes `im` (its pixels `data`, of `data_type`, as `spec` says) to `path` in the format its extension names:
// the file is encoded in memory and written with checked calls, so a full disk or a file-size limit is an
// error ("" on success, else the reason: strerror, or the codec's own), never a short file reported as
// written. A format that cannot encode to memory is written by its codec and its size checked. On error
// nothing is left at `path`. With `encoded`, the file's bytes where they were encoded in memory (else empty).
std::string write_image_file(const std::string& path, const OIIO::ImageSpec& spec, OIIO::TypeDesc data_type,
                             const void* data, std::vector<unsigned char>* encoded = nullptr);

// Writes bytes to `path` with checked calls ("" on success, else strerror); on error nothing is left there.
std::string write_file_bytes(const std::string& path, const std::vector<unsigned char>& bytes);

// Content digest of a file (null if it cannot be read), remembered per
// (path, size, mtime) so a movie is hashed once per process, not once per frame.
Digest file_digest(const std::string& path);
// The same for a file just written from `bytes` and found at (size, mtime) since, without reading it back
// (read back where its size is not theirs).
Digest file_digest_of_written(const std::string& path, int64_t size, int64_t mtime_ns,
                              const std::vector<unsigned char>& bytes);
// The frames of a movie file (-1 where it cannot be opened).
int movie_frames(const std::string& path);

}  // namespace swg
