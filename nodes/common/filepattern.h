// Frame-numbered file names as compositors write them: name.%04d.exr or name.####.exr.
#pragma once
#include <string>

namespace swg::filepattern {

bool has_frame_token(const std::string& pattern);
// The file name for one frame; patterns without a token name one file for every frame.
std::string for_frame(const std::string& pattern, int frame);
bool is_movie(const std::string& path);

}  // namespace swg::filepattern
