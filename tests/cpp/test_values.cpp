#include <gtest/gtest.h>

#include <limits>

#include "graph/hash.h"
#include "graph/param.h"
#include "graph/value.h"

using namespace swg;

TEST(Digest, HexRoundTrip) {
  Digest d = hash_bytes("abc", 3);
  Digest back;
  ASSERT_TRUE(Digest::from_hex(d.hex(), back));
  EXPECT_EQ(d, back);
  EXPECT_FALSE(Digest::from_hex("xyz", back));
}

TEST(Hasher, FieldsDoNotRunTogether) {
  Hasher a, b;
  a.str("ab").str("c");
  b.str("a").str("bc");
  EXPECT_NE(a.finish(), b.finish());
}

TEST(Value, ImageDigestSeesPixelsChannelsAndWindow) {
  Image im(4, 3, Box{0, 0, 4, 3}, {"R", "G", "B", "A"});
  Digest d0 = digest_of(im);
  Image moved = im;
  moved.data = Box{1, 0, 5, 3};
  EXPECT_NE(d0, digest_of(moved));
  Image renamed = im;
  renamed.channels[3] = "Z";
  EXPECT_NE(d0, digest_of(renamed));
  Image changed = im;
  changed.pixels[7] = 1e-7f;
  EXPECT_NE(d0, digest_of(changed));
}

TEST(Value, SerializeRoundTripsEveryType) {
  Image im(2, 2, Box{0, 1, 2, 2}, {"Y"});
  im.pixels = {0.25f, -3.0f};
  Transform tr;
  tr.m[2] = 4.5;
  tr.model = "translation";
  FileRecord f{"/tmp/x.exr", 10, 20};
  for (const Value& v : {Value(im), Value(tr), Value(1.5), Value(f)}) {
    Value back;
    ASSERT_TRUE(deserialize(serialize(v), back));
    EXPECT_EQ(digest_of(v), digest_of(back));
  }
  Value junk;
  EXPECT_FALSE(deserialize(serialize(Value(im)).substr(0, 20), junk));
}

TEST(Value, EmptyAndOnePixelImages) {
  Image empty(0, 0, Box{}, {"R"});
  Value back;
  ASSERT_TRUE(deserialize(serialize(empty), back));
  EXPECT_TRUE(std::get<Image>(back).pixels.empty());
  Image one(1, 1, Box{0, 0, 1, 1}, {"R"});
  one.pixels[0] = 2.0f;
  EXPECT_FALSE(differs_by_more_than(one, one, 0.0));
  Image two = one;
  two.pixels[0] = 2.5f;
  EXPECT_TRUE(differs_by_more_than(one, two, 0.4));
  EXPECT_FALSE(differs_by_more_than(one, two, 0.5));
}

TEST(Value, ConvergenceComparesEveryElementAndShape) {
  Image a(4, 3, Box{0, 0, 4, 3}, {"R", "G"});
  Image b = a;
  b.pixels.back() = 0.5f;  // the last element only: a check that stopped early would miss it
  EXPECT_TRUE(differs_by_more_than(a, b, 0.0));
  EXPECT_FALSE(differs_by_more_than(a, b, 0.5));
  Image window(4, 3, Box{0, 0, 4, 2}, {"R", "G"});  // another data window
  EXPECT_TRUE(differs_by_more_than(a, window, 1e9));
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  Image n = a;
  n.pixels[0] = nan;
  EXPECT_TRUE(differs_by_more_than(a, n, 1e9));   // a NaN meets a number
  EXPECT_FALSE(differs_by_more_than(n, n, 0.0));  // a NaN meets a NaN
  Image i = a;
  i.pixels[0] = inf;
  EXPECT_FALSE(differs_by_more_than(i, i, 0.0));
  EXPECT_TRUE(differs_by_more_than(a, i, 1e9));
  EXPECT_TRUE(differs_by_more_than(Value(Floats{1, 2}), Value(Floats{1, 2, 3}), 1e9));
  EXPECT_TRUE(differs_by_more_than(Value(Floats{1, 2}), Value(Floats{1, 2.5}), 0.25));
  EXPECT_FALSE(differs_by_more_than(Value(1.0), Value(1.25), 0.25));
  EXPECT_TRUE(differs_by_more_than(Value(1.0), Value(Floats{1}), 1e9));  // another type
}

TEST(KeyedParam, KeyHoldsUntilTheNextKey) {
  KeyedParam p;
  p.base = 1.0;
  p.keys[10] = 2.0;
  p.keys[20] = 3.0;
  EXPECT_EQ(std::get<double>(p.at(9)), 1.0);
  EXPECT_EQ(std::get<double>(p.at(10)), 2.0);
  EXPECT_EQ(std::get<double>(p.at(19)), 2.0);
  EXPECT_EQ(std::get<double>(p.at(500)), 3.0);
}

TEST(Param, CoerceChecksTypesAndChoices) {
  ParamSpec f{"gain", ParamType::Float, 1.0, ""};
  ParamValue v = int64_t(3);
  EXPECT_EQ(coerce(f, v), "");
  EXPECT_EQ(std::get<double>(v), 3.0);
  ParamValue s = std::string("x");
  EXPECT_NE(coerce(f, s), "");
  ParamSpec c{"mode", ParamType::Choice, std::string("a"), "", {"a", "b"}};
  ParamValue bad = std::string("c");
  EXPECT_NE(coerce(c, bad).find("not one of"), std::string::npos);
  ParamSpec fl{"rgba", ParamType::Floats, std::vector<double>{0, 0, 0, 0}, "", {}, 4};
  ParamValue three = std::vector<double>{1, 2, 3};
  EXPECT_NE(coerce(fl, three), "");
}

TEST(Value, AFileRecordIsItsPathSizeAndBytesNotWhenItWasWritten) {
  FileRecord a{"/tmp/x.exr", 10, 20, Digest{1, 2}};
  FileRecord b = a;
  b.mtime_ns = 99;  // another run wrote the same bytes later
  EXPECT_EQ(digest_of(Value(a)), digest_of(Value(b)));
  b.content = Digest{1, 3};
  EXPECT_NE(digest_of(Value(a)), digest_of(Value(b)));
  Value back;
  ASSERT_TRUE(deserialize(serialize(Value(a)), back));
  EXPECT_EQ(std::get<FileRecord>(back).content, a.content);
  EXPECT_EQ(std::get<FileRecord>(back).mtime_ns, 20);
}
