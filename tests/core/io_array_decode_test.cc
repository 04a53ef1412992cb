// Whole-array decoding: base64 against absl's encoder, whitespace and bad input; binary value
// conversion of every type, byte-swapped, with the first non-finite value found.
#include "core/io/array_decode.h"

#include <cmath>
#include <limits>
#include <random>

#include "absl/strings/escaping.h"
#include "gtest/gtest.h"

namespace tetflow::io {
namespace {

TEST(DecodeBase64, InvertsAbslEscapeForEveryLengthModuloThree) {
  std::mt19937 rng(7);
  for (size_t n : {0, 1, 2, 3, 4, 5, 17, 1000, 1001, 1002}) {
    std::string bytes(n, '\0');
    for (char& c : bytes) c = static_cast<char>(rng());
    const std::string text = absl::Base64Escape(bytes);
    std::string out = "prefix";
    ASSERT_TRUE(DecodeBase64(text, &out)) << n;
    EXPECT_EQ(out, "prefix" + bytes) << n;
    // Unpadded text decodes to the same bytes.
    std::string unpadded = text;
    while (!unpadded.empty() && unpadded.back() == '=') unpadded.pop_back();
    out.clear();
    ASSERT_TRUE(DecodeBase64(unpadded, &out)) << n;
    EXPECT_EQ(out, bytes) << n;
  }
}

TEST(DecodeBase64, SkipsWhitespaceAnywhere) {
  const std::string bytes = "segmented tetrahedral meshes!";
  std::string text = absl::Base64Escape(bytes);
  std::string spaced;
  for (size_t i = 0; i < text.size(); ++i) {
    spaced += text[i];
    if (i % 5 == 2) spaced += "\n  \t";
  }
  std::string out;
  ASSERT_TRUE(DecodeBase64("  " + spaced + "\n", &out));
  EXPECT_EQ(out, bytes);
}

TEST(DecodeBase64, RejectsBadCharactersLoneTailAndTextAfterPadding) {
  std::string out;
  EXPECT_FALSE(DecodeBase64("!!!!", &out));
  EXPECT_FALSE(DecodeBase64("QUJD*", &out));
  EXPECT_FALSE(DecodeBase64("QUJDR", &out));      // one character left over
  EXPECT_FALSE(DecodeBase64("QQ==QUJD", &out));   // two padded runs back to back
  EXPECT_FALSE(DecodeBase64("Q===", &out));       // padding after a single character
  out.clear();
  EXPECT_TRUE(DecodeBase64("QQ== \n", &out));
  EXPECT_EQ(out, "A");
}

template <typename S>
std::string Bytes(std::initializer_list<S> values, bool swap) {
  std::string b;
  for (S v : values) {
    if (swap) v = ByteSwap(v);
    b.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  return b;
}

TEST(ConvertValues, EveryTypeBothByteOrders) {
  for (bool swap : {false, true}) {
    std::vector<int64_t> i(3);
    std::string b = Bytes<int8_t>({-1, 2, -128}, swap);
    EXPECT_EQ(ConvertValues(b.data(), 3, ValueType::kInt8, swap, i.data()), -1);
    EXPECT_EQ(i, (std::vector<int64_t>{-1, 2, -128}));
    b = Bytes<uint8_t>({255, 0, 10}, swap);
    ConvertValues(b.data(), 3, ValueType::kUInt8, swap, i.data());
    EXPECT_EQ(i, (std::vector<int64_t>{255, 0, 10}));
    b = Bytes<int16_t>({-300, 300, 7}, swap);
    ConvertValues(b.data(), 3, ValueType::kInt16, swap, i.data());
    EXPECT_EQ(i, (std::vector<int64_t>{-300, 300, 7}));
    b = Bytes<uint16_t>({65535, 1, 2}, swap);
    ConvertValues(b.data(), 3, ValueType::kUInt16, swap, i.data());
    EXPECT_EQ(i, (std::vector<int64_t>{65535, 1, 2}));
    b = Bytes<int32_t>({-70000, 70000, INT32_MIN}, swap);
    ConvertValues(b.data(), 3, ValueType::kInt32, swap, i.data());
    EXPECT_EQ(i, (std::vector<int64_t>{-70000, 70000, INT32_MIN}));
    b = Bytes<uint32_t>({4000000000u, 1, 2}, swap);
    ConvertValues(b.data(), 3, ValueType::kUInt32, swap, i.data());
    EXPECT_EQ(i, (std::vector<int64_t>{4000000000, 1, 2}));
    b = Bytes<int64_t>({int64_t{1} << 40, -5, 6}, swap);
    ConvertValues(b.data(), 3, ValueType::kInt64, swap, i.data());
    EXPECT_EQ(i, (std::vector<int64_t>{int64_t{1} << 40, -5, 6}));
    std::vector<double> d(3);
    b = Bytes<float>({0.5f, -2.25f, 1e30f}, swap);
    EXPECT_EQ(ConvertValues(b.data(), 3, ValueType::kFloat32, swap, d.data()), -1);
    EXPECT_EQ(d, (std::vector<double>{0.5, -2.25, double{1e30f}}));
    b = Bytes<double>({0.1, -1e-300, 3.0}, swap);
    EXPECT_EQ(ConvertValues(b.data(), 3, ValueType::kFloat64, swap, d.data()), -1);
    EXPECT_EQ(d, (std::vector<double>{0.1, -1e-300, 3.0}));
  }
}

TEST(ConvertValues, ReportsTheFirstNonFiniteValue) {
  std::vector<double> d(4);
  const std::string b =
      Bytes<double>({1.0, 2.0, std::numeric_limits<double>::quiet_NaN(), INFINITY}, false);
  EXPECT_EQ(ConvertValues(b.data(), 4, ValueType::kFloat64, false, d.data()), 2);
  const std::string f = Bytes<float>({1.0f, -INFINITY}, true);
  EXPECT_EQ(ConvertValues(f.data(), 2, ValueType::kFloat32, true, d.data()), 1);
}

}  // namespace
}  // namespace tetflow::io
