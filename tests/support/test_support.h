// Helpers shared by the tests: small hand-made meshes and the optional shared corpus.
#pragma once

#include <string>

#include "core/mesh/segmented_mesh.h"

namespace tetflow::testing {

// Path of a file in tests/data.
std::string DataPath(const std::string& name);
// Path of a file in ../shared/corpus, or "" when the shared folder is absent. Tests call
// GTEST_SKIP() with a message naming the missing file in that case (see CORPUS_OR_SKIP).
std::string CorpusPath(const std::string& name);
// `raw` gzip-compressed (level 9), as a .gz file holds it.
std::string Gzip(const std::string& raw);
// A fresh temporary directory for one test.
std::string TempDir();

// The regular tet with unit edges, positively oriented.
SegmentedMesh RegularTet();
// An n x n x n grid of unit cubes over [0,n]^3, each cube split into 6 tets (Kuhn), with
// label(i,j,k) of the cube's lower corner given by `label` (defaults to 1).
SegmentedMesh CubeGrid(int n, int (*label)(int, int, int) = nullptr);

}  // namespace tetflow::testing

#define CORPUS_OR_SKIP(var, name)                                                       \
  const std::string var = ::tetflow::testing::CorpusPath(name);                        \
  if (var.empty()) GTEST_SKIP() << "shared corpus file " << (name)                      \
                                << " not found (../shared/corpus is absent): skipped"
