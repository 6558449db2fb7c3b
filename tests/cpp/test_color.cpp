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

#include <OpenImageIO/imageio.h>

namespace {

TEST(Color, Code8IsTheConversionAndQuantisationBitForBit) {
  const swg::color::Quantize8 quantize = [](const float* src, uint8_t* dst, size_t n) {
    OIIO::convert_pixel_values(OIIO::TypeDesc::FLOAT, src, OIIO::TypeDesc::UINT8, dst, int(n));
  };
  // Values over the whole useful range and far beyond, the specials, and every code's neighbourhood.
  std::mt19937 rng(3);
  std::vector<float> xs;
  std::uniform_real_distribution<float> unit(-0.1f, 1.2f), wide(-1e6f, 1e6f);
  for (int i = 0; i < 300000; ++i) xs.push_back(unit(rng));
  for (int i = 0; i < 20000; ++i) xs.push_back(wide(rng));
  for (int i = 0; i < 4096; ++i) xs.push_back(std::ldexp(float(i % 64) / 64.0f + 1.0f, -(i / 64)));  // tiny values
  xs.insert(xs.end(), {0.0f, -0.0f, 1.0f, std::numeric_limits<float>::quiet_NaN(),
                       std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                       std::numeric_limits<float>::max(), -std::numeric_limits<float>::max(),
                       std::numeric_limits<float>::denorm_min()});
  for (const char* space : {"sRGB", "rec709"}) {
    for (int channel : {0, 1, 2, -1}) {
      SCOPED_TRACE(std::string(space) + " channel " + std::to_string(channel));
      auto code = swg::color::encoder8(swg::color::kLinear, space, channel, quantize);
      ASSERT_TRUE(code);
      swg::Image im(int(xs.size()), 1, swg::Box{0, 0, int(xs.size()), 1}, {"R", "G", "B"});
      for (size_t i = 0; i < xs.size(); ++i) im.pixels[3 * i + size_t(std::max(channel, 0))] = xs[i];
      if (channel >= 0) swg::color::convert(im, swg::color::kLinear, space);
      std::vector<float> converted(xs.size());
      for (size_t i = 0; i < xs.size(); ++i) converted[i] = im.pixels[3 * i + size_t(std::max(channel, 0))];
      std::vector<uint8_t> expected(xs.size());
      quantize(converted.data(), expected.data(), xs.size());
      for (size_t i = 0; i < xs.size(); ++i)
        ASSERT_EQ(int(code->encode(xs[i])), int(expected[i])) << "x = " << xs[i];
    }
  }
}

}  // namespace

#include "nodes/common/pixels.h"

namespace {

TEST(Color, Quantize8IsOpenImageIOsConversionBitForBit) {
  std::mt19937 rng(4);
  std::vector<float> xs;
  std::uniform_real_distribution<float> unit(-0.1f, 1.2f), wide(-1e6f, 1e6f);
  for (int i = 0; i < 300000; ++i) xs.push_back(unit(rng));
  for (int i = 0; i < 20000; ++i) xs.push_back(wide(rng));
  for (int k = 0; k < 256; ++k)  // each code's halfway points and their neighbours
    for (float x : {(k - 0.5f) / 255.0f, (k + 0.5f) / 255.0f, k / 255.0f})
      for (float y : {std::nextafter(x, -1.0f), x, std::nextafter(x, 2.0f)}) xs.push_back(y);
  xs.insert(xs.end(), {0.0f, -0.0f, 1.0f, std::numeric_limits<float>::quiet_NaN(),
                       -std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                       -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::max(),
                       -std::numeric_limits<float>::max(), std::numeric_limits<float>::denorm_min()});
  std::vector<uint8_t> ours(xs.size()), theirs(xs.size());
  swg::pixels::quantize8(xs.data(), ours.data(), xs.size());
  OIIO::convert_pixel_values(OIIO::TypeDesc::FLOAT, xs.data(), OIIO::TypeDesc::UINT8, theirs.data(), int(xs.size()));
  for (size_t i = 0; i < xs.size(); ++i) ASSERT_EQ(int(ours[i]), int(theirs[i])) << "x = " << xs[i];
}

}  // namespace
