// color::code_tables: a file's codes converted by table are what convert() makes of their floats, bit for bit.
#include <gtest/gtest.h>

#include <random>

#include "nodes/common/color.h"

namespace {

TEST(Color, CodeTablesAreConvertsResultBitForBit) {
  for (const char* space : {"sRGB", "rec709"}) {
    SCOPED_TRACE(space);
    std::vector<float> levels(256);
    for (int i = 0; i < 256; ++i) levels[size_t(i)] = float(i) * (1.0f / 255.0f);
    const swg::color::CodeTables tables = swg::color::code_tables(levels, space, swg::color::kLinear);
    ASSERT_FALSE(tables[0].empty());
    // An RGB image of random codes, each channel independent of the others, converted pixel by pixel.
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> code(0, 255);
    const int w = 64, h = 32;
    swg::Image im(w, h, swg::Box{0, 0, w, h}, {"R", "G", "B"});
    std::vector<int> codes(im.pixels.size());
    for (size_t i = 0; i < codes.size(); ++i) im.pixels[i] = levels[size_t(codes[i] = code(rng))];
    swg::color::convert(im, space, swg::color::kLinear);
    for (size_t i = 0; i < codes.size(); ++i)
      ASSERT_EQ(im.pixels[i], tables[i % 3][size_t(codes[i])]) << "code " << codes[i] << " channel " << i % 3;
  }
}

TEST(Color, AMatteIsNotColour) {
  swg::Image matte(4, 1, swg::Box{0, 0, 4, 1}, {"A"});
  matte.pixels = {0.0f, 0.25f, 0.5f, 1.0f};
  const auto before = matte.pixels;
  swg::color::convert(matte, swg::color::kLinear, "sRGB");
  EXPECT_EQ(matte.pixels, before);
  EXPECT_TRUE(swg::color::colour_channels(matte).empty());
}

}  // namespace
