// main() of every test binary: GoogleTest's, plus skip reporting. A binary whose tests all passed
// but some were skipped (GTEST_SKIP) exits 77, which ctest reports as "Skipped" (SKIP_RETURN_CODE
// 77 on every test) instead of counting it as passed. TETFLOW_ALLOWED_SKIPS says which skips are
// acceptable where the suite runs (scripts/test sets it):
//   all (default)  every skip is reported as a skip;
//   corpus         only skips for an absent shared corpus (the message names "shared corpus");
//                  any other skip is a failure;
//   none           any skip is a failure (CI: ../shared is present, install-deps ran).
#include <cstdio>
#include <cstdlib>
#include <string>

#include <gtest/gtest.h>

namespace {

constexpr int kSkipped = 77;

std::string SkipMessage(const ::testing::TestResult& r) {
  std::string msg;
  for (int i = 0; i < r.total_part_count(); ++i) {
    const auto& part = r.GetTestPartResult(i);
    if (part.skipped()) msg += part.message();
  }
  return msg;
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  if (rc != 0) return rc;
  const ::testing::UnitTest& u = *::testing::UnitTest::GetInstance();
  if (u.skipped_test_count() == 0) return 0;
  const char* env = std::getenv("TETFLOW_ALLOWED_SKIPS");
  const std::string policy = env && *env ? env : "all";
  bool refused = false;
  for (int s = 0; s < u.total_test_suite_count(); ++s) {
    const ::testing::TestSuite& suite = *u.GetTestSuite(s);
    for (int t = 0; t < suite.total_test_count(); ++t) {
      const ::testing::TestInfo& info = *suite.GetTestInfo(t);
      if (!info.result()->Skipped()) continue;
      const std::string msg = SkipMessage(*info.result());
      const bool allowed = policy == "all" ||
                           (policy == "corpus" && msg.find("shared corpus") != std::string::npos);
      std::fprintf(stderr, "%s %s.%s: %s\n", allowed ? "skipped:" : "FAILED (skipped, not allowed):",
                   suite.name(), info.name(), msg.c_str());
      refused |= !allowed;
    }
  }
  if (refused) {
    std::fprintf(stderr, "TETFLOW_ALLOWED_SKIPS=%s: a test that must run here was skipped\n",
                 policy.c_str());
    return 1;
  }
  return kSkipped;
}
