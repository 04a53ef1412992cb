// Bad input, one test per case: each gives an InvalidArgument (or NotFound) error whose message
// starts with "PATH:" and names the line or byte offset and what is wrong.
#include <fstream>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "core/io/formats.h"
#include "core/io/mesh_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

class IoErrors : public ::testing::Test {
 protected:
  // Writes `content` to DIR/name and reads it.
  absl::Status Read(const std::string& name, const std::string& content, ReadOptions ro = {}) {
    path_ = absl::StrCat(dir_, "/", name);
    std::ofstream(path_, std::ios::binary) << content;
    return ReadMesh(path_, ro).status();
  }
  std::string dir_ = testing::TempDir();
  std::string path_;
};

constexpr char kTetHeader[] =
    "MeshVersionFormatted 1\n"
    "Dimension 3\n"
    "Vertices\n"
    "4\n"
    "0 0 0 0\n"
    "1 0 0 0\n"
    "0 1 0 0\n"
    "0 0 1 0\n";

TEST_F(IoErrors, TruncatedFile) {
  const std::string full =
      absl::StrCat(kTetHeader, "Tetrahedra\n3\n1 2 3 4 100000\n1 2 3 4 100000\n1 2 3 4 1\nEnd\n");
  const std::string cut = full.substr(0, full.rfind("1 2 3") + 4);  // "1 2 " then nothing
  const absl::Status s = Read("cut.mesh", cut);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":13: ")));
  EXPECT_THAT(std::string(s.message()), HasSubstr("unexpected end of file while reading a vertex index"));
}

TEST_F(IoErrors, TruncatedBinaryGmsh) {
  SegmentedMesh m = testing::CubeGrid(1);
  const std::string b = io::WriteGmsh41(m, true);
  const absl::Status s = Read("cut.msh", b.substr(0, b.size() - 100));
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":byte ")));
  EXPECT_THAT(std::string(s.message()), HasSubstr("truncated"));
}

TEST_F(IoErrors, WrongCount) {
  // $Nodes says 3 but holds 4 nodes.
  const absl::Status s = Read("count.msh",
                              "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n3\n1 0 0 0\n2 1 0 0\n"
                              "3 0 1 0\n4 0 0 1\n$EndNodes\n$Elements\n1\n1 4 2 1 1 1 2 3 4\n"
                              "$EndElements\n");
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":9: ")));
  EXPECT_THAT(std::string(s.message()), HasSubstr("expected $EndNodes (a count is wrong"));
}

TEST_F(IoErrors, IndexOutOfRange) {
  const absl::Status s = Read("range.mesh", absl::StrCat(kTetHeader, "Tetrahedra\n1\n1 2 3 9 1\nEnd\n"));
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":11: tet 1: vertex index 9 is out of range 1..4"));
}

TEST_F(IoErrors, UnknownGmshNode) {
  const absl::Status s = Read("node.msh",
                              "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n4\n1 0 0 0\n2 1 0 0\n"
                              "3 0 1 0\n4 0 0 1\n$EndNodes\n$Elements\n1\n1 4 2 1 1 1 2 3 77\n"
                              "$EndElements\n");
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":13: element refers to node 77 which is not in $Nodes"));
}

TEST_F(IoErrors, NanCoordinate) {
  const absl::Status s = Read("nan.mesh",
                              "MeshVersionFormatted 1\nDimension 3\nVertices\n1\n0 nan 0 0\nEnd\n");
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":5: a vertex coordinate: non-finite value 'nan'"));
}

TEST_F(IoErrors, InfCoordinate) {
  const absl::Status s = Read("inf.msh",
                              "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n1 0 0 -inf\n$EndNodes\n");
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":6: a node coordinate: non-finite value '-inf'"));
}

TEST_F(IoErrors, NanCoordinateBinary) {
  SegmentedMesh m = testing::RegularTet();
  m.points[2].y() = std::numeric_limits<double>::quiet_NaN();
  const std::string b = io::WriteMeditBinaryVersion(m, 2);
  const absl::Status s = Read("nan.meshb", b);
  // header 8 + Dimension record 12 + Vertices code/pos/count 12, then 28 bytes per vertex.
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":byte ", 8 + 12 + 12 + 2 * 28,
                                      ": vertex 3: non-finite coordinate"));
}

TEST_F(IoErrors, ZeroVolumeTet) {
  const absl::Status s = Read("flat.mesh",
                              "MeshVersionFormatted 1\nDimension 3\nVertices\n4\n0 0 0 0\n1 0 0 0\n"
                              "0 1 0 0\n1 1 0 0\nTetrahedra\n1\n1 2 3 4 1\nEnd\n");
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":11: tet 1 (line 11): zero volume")));
}

TEST_F(IoErrors, FaceSharedBy3Tets) {
  // Face (1 2 3) with apexes 4 (above), 5 (below) and 6 (above, farther).
  const absl::Status s = Read("fan.mesh",
                              "MeshVersionFormatted 1\nDimension 3\nVertices\n6\n0 0 0 0\n1 0 0 0\n"
                              "0 1 0 0\n0 0 1 0\n0 0 -1 0\n0.1 0.1 2 0\nTetrahedra\n3\n"
                              "1 2 3 4 1\n1 3 2 5 1\n1 2 3 6 2\nEnd\n");
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":")));
  EXPECT_THAT(std::string(s.message()), HasSubstr("face (1 2 3) is shared by 3 tets"));
  EXPECT_THAT(std::string(s.message()), HasSubstr("tet 1 (line 13), tet 2 (line 14), tet 3 (line 15)"));
}

TEST_F(IoErrors, UnknownKeyword) {
  const absl::Status s = Read("kw.mesh", absl::StrCat(kTetHeader, "Bogus\n3\nEnd\n"));
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":9: unknown keyword 'Bogus'"));
}

TEST_F(IoErrors, UnknownSection) {
  const absl::Status s = Read("sec.msh", "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Bogus\n$EndBogus\n");
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":4: unknown section '$Bogus'"));
}

TEST_F(IoErrors, EmptyFile) {
  const absl::Status s = Read("empty.msh", "");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":1: empty file"));
}

TEST_F(IoErrors, BinaryFileGivenAsAscii) {
  const std::string b = io::WriteMeditBinary(testing::RegularTet());
  ReadOptions ro;
  ro.format = MeshFormat::kMedit;
  const absl::Status s = Read("bin.mesh", b, ro);
  EXPECT_EQ(std::string(s.message()), absl::StrCat(path_, ":1: byte 1 is a NUL byte: this is a binary file, not "
                                             "text (wrong format or extension?)"));
}

TEST_F(IoErrors, HugeCountInSmallFile) {
  const absl::Status s = Read("huge.mesh",
                              "MeshVersionFormatted 1\nDimension 3\nVertices\n10000000000\n0 0 0 0\n");
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":4: Vertices count 10000000000 cannot fit in "
                                                          "the 9 bytes left in the file")));
}

TEST_F(IoErrors, HugeCountInSmallBinaryFile) {
  std::string b = io::WriteMeditBinaryVersion(testing::RegularTet(), 4);
  // Vertices count (int64 for version 4) at 8 + 16 (Dimension) + 4 + 8.
  const int64_t huge = int64_t{1} << 40;
  std::memcpy(b.data() + 8 + 16 + 12, &huge, 8);
  const absl::Status s = Read("huge.meshb", b);
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":byte 44: Vertices count 1099511627776 needs 32 "
                                                          "bytes each but only")));
}

TEST_F(IoErrors, HugeCountInVtu) {
  const absl::Status s = Read("huge.vtu",
                              "<VTKFile type=\"UnstructuredGrid\"><UnstructuredGrid>\n"
                              "<Piece NumberOfPoints=\"99999999999\" NumberOfCells=\"1\">\n");
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":2: NumberOfPoints 99999999999")));
  EXPECT_THAT(std::string(s.message()), HasSubstr("cannot fit"));
}

TEST_F(IoErrors, MissingFile) {
  const absl::Status s = ReadMesh(dir_ + "/nope.mesh").status();
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(std::string(s.message()), absl::StrCat(dir_, "/nope.mesh: cannot open: No such file or directory"));
}

TEST_F(IoErrors, NegativeLabel) {
  const absl::Status s = Read("label.mesh", absl::StrCat(kTetHeader, "Tetrahedra\n1\n1 2 3 4 0\nEnd\n"));
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":11: tet 1 (line 11): label 0")));
}

TEST_F(IoErrors, UnsupportedGmshVersion) {
  const absl::Status s = Read("v3.msh", "$MeshFormat\n3.0 0 8\n$EndMeshFormat\n");
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":2: MSH version 3.0 is not supported")));
}

TEST_F(IoErrors, BadBase64InVtu) {
  const absl::Status s = Read(
      "b64.vtu",
      "<VTKFile type=\"UnstructuredGrid\" header_type=\"UInt64\"><UnstructuredGrid>\n"
      "<Piece NumberOfPoints=\"1\" NumberOfCells=\"0\">\n<Points>\n"
      "<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"binary\">\n!!!!\n</DataArray>\n"
      "</Points><Cells></Cells></Piece></UnstructuredGrid></VTKFile>\n");
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":4: bad base64 data")));
}

TEST_F(IoErrors, ZlibBlockClaimingTooMuchIsRefused) {
  // One block of 10 compressed bytes claiming 1 GiB: refused before any allocation.
  std::string header;
  for (uint64_t w : {uint64_t{1}, uint64_t{1} << 30, uint64_t{1} << 30, uint64_t{10}})
    header.append(reinterpret_cast<const char*>(&w), 8);
  const absl::Status s = Read(
      "bomb.vtu",
      absl::StrCat("<VTKFile type=\"UnstructuredGrid\" header_type=\"UInt64\" "
                   "compressor=\"vtkZLibDataCompressor\"><UnstructuredGrid>\n"
                   "<Piece NumberOfPoints=\"1\" NumberOfCells=\"0\">\n<Points>\n"
                   "<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"binary\">",
                   absl::Base64Escape(header), absl::Base64Escape("0123456789"),
                   "</DataArray>\n</Points><Cells></Cells></Piece></UnstructuredGrid></VTKFile>\n"));
  EXPECT_EQ(std::string(s.message()),
            absl::StrCat(path_, ":4: compressed block 0 of 10 bytes claims 1073741824 uncompressed "
                                "bytes, more than zlib can produce"));
}

TEST_F(IoErrors, CorruptGzip) {
  std::string gz = "\x1f\x8b\x08\x00\x00\x00\x00\x00\x00\x03garbage-garbage";
  const absl::Status s = Read("bad.mesh.gz", gz);
  EXPECT_THAT(std::string(s.message()), StartsWith(absl::StrCat(path_, ":byte ")));
  EXPECT_THAT(std::string(s.message()), HasSubstr("gzip data is corrupt"));
}

}  // namespace
}  // namespace tetflow
