// The option table's ranges at their boundaries, with the exact error text (the CLI flags and the
// gRPC API both go through SetOption): every int and double option accepts its min and max and
// refuses the nearest values outside; "1e9" for an int is refused by the range check (an
// integral number out of range), so an in-range number in the same notation is accepted.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/pipeline/options.h"

namespace tetflow {
namespace {

std::string Message(const absl::Status& s) { return std::string(s.message()); }

TEST(OptionRanges, IntOptionsAtTheirBoundaries) {
  int n = 0;
  for (const OptionInfo& i : OptionTable()) {
    if (i.type != OptionInfo::Type::kInt) continue;
    ++n;
    const std::string range = absl::StrFormat("an integer in [%g, %g]", i.min, i.max);
    ImproveOptions o;
    EXPECT_TRUE(SetOption(o, i.name, absl::StrCat(int64_t(i.min))).ok()) << i.name;
    EXPECT_EQ(GetOption(o, i.name), absl::StrCat(int64_t(i.min))) << i.name;
    EXPECT_TRUE(SetOption(o, i.name, absl::StrCat(int64_t(i.max))).ok()) << i.name;
    EXPECT_EQ(GetOption(o, i.name), absl::StrCat(int64_t(i.max))) << i.name;
    for (const std::string& bad : {absl::StrCat(int64_t(i.min) - 1), absl::StrCat(int64_t(i.max) + 1),
                                  std::string("1e9"), std::string("-1e9"), std::string("99999999999"),
                                  std::string("2.5"), std::string("nan"), std::string("ten")}) {
      ImproveOptions p;
      const absl::Status s = SetOption(p, i.name, bad);
      EXPECT_TRUE(absl::IsInvalidArgument(s)) << i.name << " = " << bad;
      EXPECT_EQ(Message(s), absl::StrCat("option '", i.name, "': '", bad, "' is not ", range));
      EXPECT_EQ(GetOption(p, i.name), i.default_value) << i.name << ": a refused value must not be set";
    }
    // The same notation in range is a number like any other: the range check refuses "1e9".
    ImproveOptions q;
    const std::string sci = absl::StrFormat("%.17ge0", i.max);
    EXPECT_TRUE(SetOption(q, i.name, sci).ok()) << i.name << " = " << sci << ": " << SetOption(q, i.name, sci);
    EXPECT_EQ(GetOption(q, i.name), absl::StrCat(int64_t(i.max)));
  }
  EXPECT_GT(n, 5);
}

TEST(OptionRanges, DoubleOptionsAtTheirBoundaries) {
  int n = 0;
  for (const OptionInfo& i : OptionTable()) {
    if (i.type != OptionInfo::Type::kDouble) continue;
    ++n;
    const std::string range = absl::StrFormat("a number in [%g, %g]", i.min, i.max);
    for (double ok : {i.min, i.max}) {
      ImproveOptions o;
      EXPECT_TRUE(SetOption(o, i.name, absl::StrFormat("%.17g", ok)).ok()) << i.name << " = " << ok;
    }
    for (const std::string& bad :
         {absl::StrFormat("%.17g", std::nextafter(i.min, -1e300)),
          absl::StrFormat("%.17g", std::nextafter(i.max, 1e300)), std::string("nan"),
          std::string("inf"), std::string("-inf"), std::string("1e400"), std::string("0.5x")}) {
      ImproveOptions p;
      const absl::Status s = SetOption(p, i.name, bad);
      EXPECT_TRUE(absl::IsInvalidArgument(s)) << i.name << " = " << bad;
      EXPECT_EQ(Message(s), absl::StrCat("option '", i.name, "': '", bad, "' is not ", range));
      EXPECT_EQ(GetOption(p, i.name), i.default_value) << i.name;
    }
  }
  EXPECT_GT(n, 5);
}

TEST(OptionRanges, BoolsChoicesAndUnknownNames) {
  ImproveOptions o;
  for (const char* t : {"true", "1", "yes", "on", " TRUE "}) {
    o.topology = false;
    ASSERT_TRUE(SetOption(o, "topology", t).ok()) << t;
    EXPECT_TRUE(o.topology) << t;
  }
  for (const char* f : {"false", "0", "no", "off"}) {
    o.topology = true;
    ASSERT_TRUE(SetOption(o, "topology", f).ok()) << f;
    EXPECT_FALSE(o.topology) << f;
  }
  EXPECT_EQ(Message(SetOption(o, "topology", "2")), "option 'topology': '2' is not true or false");
  ASSERT_TRUE(SetOption(o, "interior_measure", "dihedral").ok());
  EXPECT_EQ(o.interior_measure, "dihedral");
  const absl::Status c = SetOption(o, "interior_measure", "angles");
  EXPECT_TRUE(absl::IsInvalidArgument(c));
  EXPECT_EQ(Message(c).rfind("option 'interior_measure': 'angles' is not one of ", 0), 0u) << c;
  EXPECT_EQ(Message(SetOption(o, "no_such_option", "1")), "unknown option 'no_such_option'");
}

}  // namespace
}  // namespace tetflow
