// Every reader against every writer: mesh -> write format A -> read -> the same points (bit
// for bit), tets, labels, triangles and names; on hand-made meshes and on the shared corpus.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <set>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/io/formats.h"
#include "core/io/mesh_io.h"
#include "gtest/gtest.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

struct Variant {
  const char* name;  // file name used
  MeshFormat format;
  bool binary, compress;
  bool names;  // physical names survive
};

const Variant kVariants[] = {
    {"a.mesh", MeshFormat::kMedit, false, false, false},
    {"a.meshb", MeshFormat::kMeditBinary, false, false, false},
    {"a.msh", MeshFormat::kGmsh22, false, false, true},
    {"b.msh", MeshFormat::kGmsh22, true, false, true},
    {"c.msh", MeshFormat::kGmsh41, false, false, true},
    {"d.msh", MeshFormat::kGmsh41, true, false, true},
    {"a.vtu", MeshFormat::kVtu, false, false, false},
    {"b.vtu", MeshFormat::kVtu, true, false, false},
    {"c.vtu", MeshFormat::kVtu, true, true, false},
    {"a.vtk", MeshFormat::kVtk, false, false, false},
    {"b.vtk", MeshFormat::kVtk, true, false, false},
    {"a.1.node", MeshFormat::kTetgen, false, false, false},
    {"gz.mesh.gz", MeshFormat::kMedit, false, false, false},
    {"gz.msh.gz", MeshFormat::kGmsh41, true, false, true},
    {"gz.vtu.gz", MeshFormat::kVtu, false, false, false},
};

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void ExpectSame(const SegmentedMesh& a, const SegmentedMesh& b, bool names, const std::string& what) {
  ASSERT_EQ(a.points.size(), b.points.size()) << what;
  size_t bad = 0;
  for (size_t i = 0; i < a.points.size(); ++i)
    for (int k = 0; k < 3; ++k)
      if (!SameBits(a.points[i][k], b.points[i][k]) && bad++ < 3)
        ADD_FAILURE() << what << ": point " << i << " coordinate " << k << ": "
                      << a.points[i][k] << " vs " << b.points[i][k];
  EXPECT_EQ(bad, 0u) << what;
  EXPECT_EQ(a.tets, b.tets) << what;
  EXPECT_EQ(a.labels, b.labels) << what;
  EXPECT_EQ(a.triangles, b.triangles) << what;
  EXPECT_EQ(a.triangle_labels, b.triangle_labels) << what;
  if (names) {
    EXPECT_EQ(a.volume_names, b.volume_names) << what;
    EXPECT_EQ(a.surface_names, b.surface_names) << what;
  }
}

// A 2x2x2 cube grid with labels 1..3 (one large label value to test bit-exactness), boundary
// triangles with refs, coordinates that need all 17 digits, and physical names.
SegmentedMesh HandMade() {
  SegmentedMesh m = testing::CubeGrid(2, [](int i, int j, int k) {
    return i == 0 ? 1 : (j == 0 ? 2 : (k == 0 ? 2147483647 : 3));
  });
  for (Vec3& p : m.points) p = p * 0.1 + Vec3(1.0 / 3.0, -2.0 / 7.0, 1e-17);
  // An unreferenced vertex with values that need every digit (and a negative zero).
  m.points.push_back(Vec3(0.1 + 0.2, -0.0, 123456789.123456789));
  // Two triangles of the z = 0 face.
  m.triangles = {{0, 1, 4}, {0, 4, 3}};
  m.triangle_labels = {1002, -7};
  m.volume_names = {{1, "grain one"}, {3, "matrix"}};
  m.surface_names = {{1002, "interface 1-2"}};
  return m;
}

TEST(IoRoundTrip, HandMadeThroughEveryWriter) {
  const SegmentedMesh m = HandMade();
  const std::string dir = testing::TempDir();
  for (const Variant& v : kVariants) {
    const std::string path = absl::StrCat(dir, "/", v.name);
    WriteOptions wo;
    wo.format = v.format;
    wo.binary = v.binary;
    wo.compress = v.compress;
    ASSERT_TRUE(WriteMesh(m, path, wo).ok()) << v.name << ": " << WriteMesh(m, path, wo);
    ReadReport rep;
    auto r = ReadMesh(path, {}, &rep);
    ASSERT_TRUE(r.ok()) << v.name << ": " << r.status();
    EXPECT_EQ(rep.reoriented, 0u) << v.name;
    EXPECT_EQ(FormatName(rep.format), FormatName(v.format)) << v.name;
    ExpectSame(m, *r, v.names, v.name);
  }
}

TEST(IoRoundTrip, HandMadeThroughBytes) {
  const SegmentedMesh m = HandMade();
  for (const Variant& v : kVariants) {
    if (v.format == MeshFormat::kTetgen) continue;
    WriteOptions wo;
    wo.binary = v.binary;
    wo.compress = v.compress;
    wo.gzip = absl::EndsWith(v.name, ".gz");
    auto bytes = WriteMeshToBytes(m, v.format, wo);
    ASSERT_TRUE(bytes.ok()) << v.name << ": " << bytes.status();
    ReadOptions ro;
    ro.format = v.format;
    auto r = ReadMeshFromBytes(*bytes, "memory", ro);
    ASSERT_TRUE(r.ok()) << v.name << ": " << r.status();
    ExpectSame(m, *r, v.names, absl::StrCat(v.name, " (bytes)"));
  }
}

TEST(IoRoundTrip, MeditBinaryEveryVersion) {
  const SegmentedMesh m = HandMade();
  for (int version = 2; version <= 4; ++version) {
    const std::string b = io::WriteMeditBinaryVersion(m, version);
    ReadOptions ro;
    ro.format = MeshFormat::kMeditBinary;
    auto r = ReadMeshFromBytes(b, "v.meshb", ro);
    ASSERT_TRUE(r.ok()) << version << ": " << r.status();
    ExpectSame(m, *r, false, absl::StrCat("meshb version ", version));
  }
  // Version 1 stores floats: the points come back rounded to float, the rest exactly.
  const std::string b1 = io::WriteMeditBinaryVersion(m, 1);
  auto r1 = ReadMeshFromBytes(b1, "v1.meshb");
  ASSERT_TRUE(r1.ok()) << r1.status();
  ASSERT_EQ(r1->points.size(), m.points.size());
  for (size_t i = 0; i < m.points.size(); ++i)
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(r1->points[i][k], static_cast<double>(static_cast<float>(m.points[i][k])));
  EXPECT_EQ(r1->tets, m.tets);
  EXPECT_EQ(r1->labels, m.labels);
}

TEST(IoRoundTrip, ExtremeDoublesAreExact) {
  SegmentedMesh m = testing::RegularTet();
  m.points.push_back(Vec3(std::numeric_limits<double>::max(), std::numeric_limits<double>::min(),
                          std::numeric_limits<double>::denorm_min()));
  m.points.push_back(Vec3(-std::numeric_limits<double>::max(), 1.0 + std::numeric_limits<double>::epsilon(),
                          -1e-310));
  for (MeshFormat f : {MeshFormat::kMedit, MeshFormat::kGmsh22, MeshFormat::kGmsh41,
                       MeshFormat::kVtu, MeshFormat::kVtk}) {
    auto bytes = WriteMeshToBytes(m, f);
    ASSERT_TRUE(bytes.ok());
    ReadOptions ro;
    ro.format = f;
    auto r = ReadMeshFromBytes(*bytes, "x", ro);
    ASSERT_TRUE(r.ok()) << FormatName(f) << ": " << r.status();
    ExpectSame(m, *r, false, FormatName(f));
  }
}

TEST(IoRoundTrip, SurfaceOnlyMesh) {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
  m.triangle_labels = {1, 1, 2, 1002};
  for (const Variant& v : kVariants) {
    auto bytes = WriteMeshToBytes(m, v.format == MeshFormat::kTetgen ? MeshFormat::kMedit : v.format,
                                  {MeshFormat::kAuto, v.binary, v.compress, false});
    ASSERT_TRUE(bytes.ok()) << v.name;
    ReadOptions ro;
    ro.format = v.format == MeshFormat::kTetgen ? MeshFormat::kMedit : v.format;
    auto r = ReadMeshFromBytes(*bytes, "surface", ro);
    ASSERT_TRUE(r.ok()) << v.name << ": " << r.status();
    EXPECT_TRUE(r->is_surface_only()) << v.name;
    ExpectSame(m, *r, false, v.name);
  }
}

// ---- the shared corpus ----

void CorpusRoundTrip(const std::string& path) {
  ReadReport rep;
  auto m = ReadMesh(path, {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(rep.reoriented, 0u) << "corpus files are positively oriented";
  const std::string dir = testing::TempDir();
  for (const Variant& v : kVariants) {
    const std::string out = absl::StrCat(dir, "/", v.name);
    WriteOptions wo;
    wo.format = v.format;
    wo.binary = v.binary;
    wo.compress = v.compress;
    ASSERT_TRUE(WriteMesh(*m, out, wo).ok()) << v.name;
    auto r = ReadMesh(out);
    ASSERT_TRUE(r.ok()) << v.name << ": " << r.status();
    ExpectSame(*m, *r, v.names, absl::StrCat(path, " via ", v.name));
  }
  std::filesystem::remove_all(dir);
}

TEST(IoCorpus, Poly52SmallMeshRoundTrips) {
  CORPUS_OR_SKIP(p, "poly52_small.mesh");
  CorpusRoundTrip(p);
}
TEST(IoCorpus, Poly52SmallMshRoundTrips) {
  CORPUS_OR_SKIP(p, "poly52_small.msh");
  CorpusRoundTrip(p);
}
TEST(IoCorpus, GmshMultiSmallMsh41RoundTrips) {
  CORPUS_OR_SKIP(p, "gmsh_multi_small.msh");
  CorpusRoundTrip(p);
}
TEST(IoCorpus, TetgenRoundTrips) {
  CORPUS_OR_SKIP(p, "tetgen/tetgen_regions_small.1.node");
  CorpusRoundTrip(p);
}
TEST(IoCorpus, SurfaceMeshRoundTrips) {
  CORPUS_OR_SKIP(p, "poly52_small_surface.mesh");
  ReadReport rep;
  auto m = ReadMesh(p, {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(m->is_surface_only());
  EXPECT_EQ(m->points.size(), 4478u);
  EXPECT_EQ(m->triangles.size(), 11029u);
  CorpusRoundTrip(p);
}

TEST(IoCorpus, FiguresOfTheCorpusReadme) {
  struct Case {
    const char* file;
    size_t v, t, labels;
  } cases[] = {{"poly52_small.mesh", 4585, 21719, 52},    {"poly52_small.msh", 4585, 21719, 52},
               {"gmsh_multi_small.msh", 3897, 18840, 14}, {"gmsh_multi_small.mesh", 3897, 18840, 14},
               {"single_t20_small.msh", 5315, 23371, 1},  {"tetgen_regions_small.mesh", 3981, 22896, 4},
               {"tetgen/tetgen_regions_small.1.ele", 3981, 22896, 4}};
  for (const Case& c : cases) {
    const std::string p = testing::CorpusPath(c.file);
    if (p.empty()) GTEST_SKIP() << "shared corpus file " << c.file << " not found: skipped";
    auto m = ReadMesh(p);
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_EQ(m->points.size(), c.v) << c.file;
    EXPECT_EQ(m->tets.size(), c.t) << c.file;
    std::set<int32_t> labels(m->labels.begin(), m->labels.end());
    EXPECT_EQ(labels.size(), c.labels) << c.file;
    EXPECT_GE(*labels.begin(), 1) << c.file;
  }
}

// The README says these pairs are the same mesh: same vertices, same tets in the same order.
void ExpectSameMesh(const char* a, const char* b) {
  const std::string pa = testing::CorpusPath(a), pb = testing::CorpusPath(b);
  if (pa.empty() || pb.empty()) GTEST_SKIP() << "shared corpus file " << a << " or " << b << " not found: skipped";
  auto ma = ReadMesh(pa);
  auto mb = ReadMesh(pb);
  ASSERT_TRUE(ma.ok()) << ma.status();
  ASSERT_TRUE(mb.ok()) << mb.status();
  ExpectSame(*ma, *mb, false, absl::StrCat(a, " vs ", b));
}
TEST(IoCorpus, Poly52MeshAndMshAreIdentical) { ExpectSameMesh("poly52_small.mesh", "poly52_small.msh"); }
TEST(IoCorpus, GmshMultiMeshAndMshAreIdentical) {
  ExpectSameMesh("gmsh_multi_small.mesh", "gmsh_multi_small.msh");
}
TEST(IoCorpus, TetgenAndMeshAreIdentical) {
  ExpectSameMesh("tetgen_regions_small.mesh", "tetgen/tetgen_regions_small.1.node");
}

}  // namespace
}  // namespace tetflow
