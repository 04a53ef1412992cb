// Format details on hand-made files: names and extensions, what each reader keeps and what it
// reports as ignored, label rules (physical vs elementary tag, label array names), index bases.
#include <algorithm>
#include <fstream>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "core/io/mesh_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using ::testing::ElementsAre;

absl::StatusOr<SegmentedMesh> FromText(const std::string& text, MeshFormat f, ReadReport* rep = nullptr) {
  ReadOptions ro;
  ro.format = f;
  return ReadMeshFromBytes(text, "t", ro, rep);
}

TEST(IoFormats, FormatFromPath) {
  EXPECT_EQ(FormatFromPath("a/b.mesh"), MeshFormat::kMedit);
  EXPECT_EQ(FormatFromPath("a/b.MESHB"), MeshFormat::kMeditBinary);
  EXPECT_EQ(FormatFromPath("b.msh"), MeshFormat::kGmsh41);
  EXPECT_EQ(FormatFromPath("b.msh.gz"), MeshFormat::kGmsh41);
  EXPECT_EQ(FormatFromPath("b.vtu.gz"), MeshFormat::kVtu);
  EXPECT_EQ(FormatFromPath("b.vtk"), MeshFormat::kVtk);
  EXPECT_EQ(FormatFromPath("x.1.node"), MeshFormat::kTetgen);
  EXPECT_EQ(FormatFromPath("x.1.ele"), MeshFormat::kTetgen);
  EXPECT_EQ(FormatFromPath("dir.v2/file"), MeshFormat::kAuto);
  EXPECT_EQ(FormatFromPath("file.txt"), MeshFormat::kAuto);
  EXPECT_EQ(*ParseFormatName("MSH2"), MeshFormat::kGmsh22);
  EXPECT_EQ(*ParseFormatName("tetgen"), MeshFormat::kTetgen);
  EXPECT_EQ(std::string(ParseFormatName("stl").status().message()),
            "unknown mesh format 'stl' (known: mesh meshb msh msh2 msh4 vtu vtk tetgen)");
}

TEST(IoFormats, SniffsTheFormatOfAnUnknownExtension) {
  const std::string dir = testing::TempDir();
  ASSERT_TRUE(WriteMesh(testing::RegularTet(), dir + "/x.data", {MeshFormat::kGmsh22}).ok());
  ReadReport rep;
  auto m = ReadMesh(dir + "/x.data", {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(rep.format, MeshFormat::kGmsh22);
}

TEST(IoFormats, MeditIgnoredSectionsAreReported) {
  ReadReport rep;
  const std::string text =
      "MeshVersionFormatted 1\nDimension\n3\n# a comment\nVertices\n4\n0 0 0 1\n1 0 0 0\n0 1 0 0\n"
      "0 0 1 0\nEdges\n1\n1 2 7\nCorners\n2\n1 2\nRidges\n1\n1\nRequiredVertices\n1\n3\n"
      "Triangles\n1\n1 3 2 12\nTetrahedra\n1\n1 2 3 4 5\nEnd\n";
  auto m = FromText(text, MeshFormat::kMedit, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->labels, std::vector<int32_t>{5});
  EXPECT_EQ(m->triangle_labels, std::vector<int32_t>{12});
  EXPECT_THAT(rep.ignored, ElementsAre("Vertices: 1 nonzero vertex refs ignored (line 5)",
                                       "Edges: 1 entries ignored (line 11)",
                                       "Corners: 2 entries ignored (line 14)",
                                       "Ridges: 1 entries ignored (line 17)",
                                       "RequiredVertices: 1 entries ignored (line 20)"));
  EXPECT_EQ(rep.bytes, text.size());
}

TEST(IoFormats, NegativeTetIsReorientedAndCounted) {
  ReadReport rep;
  auto m = FromText("MeshVersionFormatted 1\nDimension 3\nVertices\n4\n0 0 0 0\n1 0 0 0\n0 1 0 0\n"
                    "0 0 1 0\nTetrahedra\n1\n1 3 2 4 1\nEnd\n",
                    MeshFormat::kMedit, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(rep.reoriented, 1u);
  EXPECT_EQ(m->tets[0], (Tet{0, 2, 3, 1}));
}

TEST(IoFormats, Gmsh22MixedElementsPhysicalOrElementaryTag) {
  ReadReport rep;
  auto m = FromText(
      "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n3\n3 7 \"left part\"\n2 9 \"skin\"\n"
      "1 4 \"edge\"\n$EndPhysicalNames\n$Nodes\n5\n10 0 0 0\n20 1 0 0\n30 0 1 0\n40 0 0 1\n"
      "50 0 0 -1\n$EndNodes\n$Elements\n6\n1 15 2 0 1 10\n2 1 2 4 1 10 20\n3 2 2 9 3 10 20 30\n"
      "4 4 2 7 1 10 20 30 40\n5 4 2 0 8 10 30 20 50\n6 1 2 4 1 20 30\n$EndElements\n",
      MeshFormat::kGmsh22, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->tets, (std::vector<Tet>{{0, 1, 2, 3}, {0, 2, 1, 4}}));
  EXPECT_EQ(m->labels, (std::vector<int32_t>{7, 8}));  // physical 0: the elementary tag
  EXPECT_EQ(m->triangles, (std::vector<Tri>{{0, 1, 2}}));
  EXPECT_EQ(m->triangle_labels, std::vector<int32_t>{9});
  EXPECT_EQ(m->volume_names, (std::map<int32_t, std::string>{{7, "left part"}}));
  EXPECT_EQ(m->surface_names, (std::map<int32_t, std::string>{{9, "skin"}}));
  EXPECT_THAT(rep.ignored,
              ElementsAre("$PhysicalNames: 1 names of dimension 0 or 1 ignored",
                          "$Elements: 2 elements of type 1 (2 nodes) ignored; only tets (4) and "
                          "triangles (2) are kept",
                          "$Elements: 1 elements of type 15 (1 nodes) ignored; only tets (4) and "
                          "triangles (2) are kept"));
}

TEST(IoFormats, Gmsh41EntityPhysicalTagOrEntityTag) {
  // Volume 1 has physical tag 42, volume 2 has none: its elements get the entity tag 2.
  ReadReport rep;
  auto m = FromText(
      "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Entities\n0 0 0 2\n"
      "1 0 0 0 1 1 1 1 42 0\n2 0 0 -1 1 1 0 0 0\n$EndEntities\n"
      "$Nodes\n1 5 1 5\n3 1 0 5\n1\n2\n3\n4\n5\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n0 0 -1\n$EndNodes\n"
      "$Elements\n3 3 1 3\n3 1 4 1\n1 1 2 3 4\n3 2 4 1\n2 1 3 2 5\n0 1 15 1\n3 1\n$EndElements\n",
      MeshFormat::kGmsh41, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->labels, (std::vector<int32_t>{42, 2}));
  EXPECT_EQ(rep.format, MeshFormat::kGmsh41);
  EXPECT_THAT(rep.ignored, ElementsAre("$Elements: 1 elements of type 15 (1 nodes) ignored; only "
                                       "tets (4) and triangles (2) are kept"));
}

TEST(IoFormats, Gmsh41SkipsKnownSectionsKnowingly) {
  SegmentedMesh t = testing::RegularTet();
  auto b = WriteMeshToBytes(t, MeshFormat::kGmsh41);
  ASSERT_TRUE(b.ok());
  const std::string text = *b + "$NodeData\n1\n\"u\"\n1\n0.0\n3\n0\n1\n4\n1 0\n2 0\n3 0\n4 0\n$EndNodeData\n";
  ReadReport rep;
  auto m = FromText(text, MeshFormat::kGmsh41, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(rep.ignored.size(), 1u);
  EXPECT_THAT(rep.ignored[0], ::testing::StartsWith("$NodeData section ignored (line "));
}

TEST(IoFormats, VtkLegacyPicksTheLabelArrayByName) {
  auto m = FromText(
      "# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 float\n"
      "0 0 0 1 0 0 0 1 0 0 0 1\nCELLS 2 8\n4 0 1 2 3\n2 0 1\nCELL_TYPES 2\n10 3\n"
      "CELL_DATA 2\nSCALARS CellEntityIds int 1\nLOOKUP_TABLE default\n5 5\n"
      "FIELD FieldData 1\nmaterial 1 2 int\n9 9\n",
      MeshFormat::kVtk);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->labels, std::vector<int32_t>{9});  // "material" is preferred to "CellEntityIds"
}

TEST(IoFormats, VtkLegacy5OffsetsConnectivity) {
  ReadReport rep;
  auto m = FromText(
      "# vtk DataFile Version 5.1\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 double\n"
      "0 0 0 1 0 0 0 1 0 0 0 1\nCELLS 3 7\nOFFSETS vtktypeint64\n0 4 7\n"
      "CONNECTIVITY vtktypeint64\n0 1 2 3 0 2 1\nCELL_TYPES 2\n10 5\n"
      "CELL_DATA 2\nSCALARS gmsh:physical int 1\nLOOKUP_TABLE default\n3 4\n",
      MeshFormat::kVtk, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->labels, std::vector<int32_t>{3});
  EXPECT_EQ(m->triangles, (std::vector<Tri>{{0, 2, 1}}));
  EXPECT_EQ(m->triangle_labels, std::vector<int32_t>{4});
}

TEST(IoFormats, VtuAsciiWithMeditRef) {
  auto m = FromText(
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\">\n"
      "<UnstructuredGrid><Piece NumberOfPoints=\"4\" NumberOfCells=\"1\">\n"
      "<Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">"
      "0 0 0 1 0 0 0 1 0 0 0 1</DataArray></Points>\n<Cells>\n"
      "<DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">0 1 2 3</DataArray>\n"
      "<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">4</DataArray>\n"
      "<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">10</DataArray>\n</Cells>\n"
      "<CellData><DataArray type=\"Int32\" Name=\"medit:ref\" format=\"ascii\">17</DataArray>"
      "</CellData></Piece></UnstructuredGrid></VTKFile>\n",
      MeshFormat::kVtu);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->labels, std::vector<int32_t>{17});
}

// VTK's own inline binary layout: the UInt32 byte-count header and the data base64-encoded
// separately (so padding sits inside the text), the data broken over lines, big-endian bytes.
TEST(IoFormats, VtuBinaryHeaderEncodedApartBigEndianAndLineBroken) {
  auto be = [](auto v) {
    std::string b(reinterpret_cast<const char*>(&v), sizeof v);
    std::reverse(b.begin(), b.end());
    return b;
  };
  auto array = [&](const std::string& data) {
    std::string text = absl::Base64Escape(be(static_cast<uint32_t>(data.size())));
    const std::string body = absl::Base64Escape(data);
    for (size_t i = 0; i < body.size(); i += 8) absl::StrAppend(&text, "\n   ", body.substr(i, 8));
    return text;
  };
  std::string pts, conn, off, types, label;
  const double xyz[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  for (double x : xyz) pts += be(x);
  for (int32_t v : {0, 1, 2, 3}) conn += be(v);
  off = be(int32_t{4});
  types = std::string(1, '\x0a');
  label = be(int32_t{123456});
  auto m = FromText(
      absl::StrCat(
          "<VTKFile type=\"UnstructuredGrid\" byte_order=\"BigEndian\">\n"
          "<UnstructuredGrid><Piece NumberOfPoints=\"4\" NumberOfCells=\"1\">\n<Points>"
          "<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"binary\">",
          array(pts), "</DataArray></Points>\n<Cells>\n"
          "<DataArray type=\"Int32\" Name=\"connectivity\" format=\"binary\">", array(conn),
          "</DataArray>\n<DataArray type=\"Int32\" Name=\"offsets\" format=\"binary\">", array(off),
          "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"binary\">", array(types),
          "</DataArray>\n</Cells>\n<CellData><DataArray type=\"Int32\" Name=\"label\" "
          "format=\"binary\">", array(label),
          "</DataArray></CellData></Piece></UnstructuredGrid></VTKFile>\n"),
      MeshFormat::kVtu);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->points.size(), 4u);
  EXPECT_EQ(m->points[3], Vec3(0, 0, 1));
  EXPECT_EQ(m->tets, (std::vector<Tet>{{0, 1, 2, 3}}));
  EXPECT_EQ(m->labels, std::vector<int32_t>{123456});
}

TEST(IoFormats, TetgenZeroBased) {
  const std::string dir = testing::TempDir();
  std::ofstream(dir + "/z.node") << "# comment\n4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n";
  std::ofstream(dir + "/z.ele") << "1 4 1\n0 0 1 2 3 6\n";
  ReadReport rep;
  auto m = ReadMesh(dir + "/z.ele", {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->tets[0], (Tet{0, 1, 2, 3}));
  EXPECT_EQ(m->labels, std::vector<int32_t>{6});
  // The stem names the pair too; a region attribute < 1 is rejected by validation.
  std::ofstream(dir + "/z.ele") << "1 4 1\n0 0 1 2 3 -3\n";
  m = ReadMesh(dir + "/z", {MeshFormat::kTetgen, {}, false}, &rep);
  EXPECT_EQ(std::string(m.status().message()),
            dir + "/z.ele:2: tet 1 (line 2): label -3; tet labels must be >= 1 (0 means the exterior)");
  // Out of range for 0-based numbering.
  std::ofstream(dir + "/z.ele") << "1 4 1\n0 0 1 2 4 1\n";
  m = ReadMesh(dir + "/z.node", {}, &rep);
  EXPECT_EQ(std::string(m.status().message()), dir + "/z.ele:2: vertex index 4 is out of range 0..3");
}

}  // namespace
}  // namespace tetflow
