// The decoded-size budget: compressed and encoded input (gzip, VTU zlib blocks, base64) may
// not expand past ReadOptions::max_decoded_bytes; the read fails with RESOURCE_EXHAUSTED naming
// the limit, before the memory is allocated. And the VTU block headers are checked against
// the data that is left.
#include <zlib.h>

#include <cstring>
#include <fstream>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "core/io/mesh_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using ::testing::HasSubstr;

std::string WriteTemp(const std::string& name, const std::string& bytes) {
  const std::string p = absl::StrCat(::testing::TempDir(), "/", name);
  std::ofstream(p, std::ios::binary) << bytes;
  return p;
}

constexpr int64_t kMiB = 1 << 20;

TEST(DecodeBudget, GzipOfZerosPastTheLimitIsResourceExhaustedNamingTheLimit) {
  // 64 MiB of zeros in about 64 KiB of gzip.
  const std::string gz = testing::Gzip(std::string(64 * kMiB, '\0'));
  ASSERT_LT(gz.size(), 200u << 10);
  const std::string path = WriteTemp("zeros.mesh.gz", gz);
  ReadOptions ro;
  ro.max_decoded_bytes = 16 * kMiB;
  auto m = ReadMesh(path, ro);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kResourceExhausted) << m.status();
  EXPECT_THAT(std::string(m.status().message()), HasSubstr(path));
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("decoded-size limit of 16777216 bytes"));
  // The same bytes in memory (the server's path).
  auto b = ReadMeshFromBytes(gz, "zeros.mesh.gz", ro);
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), absl::StatusCode::kResourceExhausted) << b.status();
  EXPECT_THAT(std::string(b.status().message()), HasSubstr("decoded-size limit of 16777216 bytes"));
}

TEST(DecodeBudget, GzipUnderTheLimitReads) {
  const SegmentedMesh mesh = testing::CubeGrid(3);
  auto text = WriteMeshToBytes(mesh, MeshFormat::kMedit);
  ASSERT_TRUE(text.ok());
  ReadOptions ro;
  ro.max_decoded_bytes = static_cast<int64_t>(text->size());  // exactly enough
  auto m = ReadMesh(WriteTemp("cube.mesh.gz", testing::Gzip(*text)), ro);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->tets.size(), mesh.tets.size());
  auto b = ReadMeshFromBytes(testing::Gzip(*text), "cube.mesh.gz", ro);
  ASSERT_TRUE(b.ok()) << b.status();
  ro.max_decoded_bytes = static_cast<int64_t>(text->size()) - 1;  // one byte short
  EXPECT_EQ(ReadMeshFromBytes(testing::Gzip(*text), "cube.mesh.gz", ro).status().code(),
            absl::StatusCode::kResourceExhausted);
}

// A VTU whose points array is `nb` zlib blocks of 32 KiB of zeros each (about 60 bytes each).
std::string VtuOfZeroBlocks(int nb) {
  constexpr size_t kBlock = 1 << 15;
  const std::string zeros(kBlock, '\0');
  std::string block(compressBound(kBlock), '\0');
  uLongf n = block.size();
  EXPECT_EQ(compress2(reinterpret_cast<Bytef*>(block.data()), &n,
                      reinterpret_cast<const Bytef*>(zeros.data()), kBlock, 9),
            Z_OK);
  block.resize(n);
  std::string header, data;
  auto word = [&](uint64_t v) { header.append(reinterpret_cast<const char*>(&v), 8); };
  word(nb);
  word(kBlock);
  word(0);
  for (int i = 0; i < nb; ++i) {
    word(block.size());
    data += block;
  }
  const int64_t np = 4;  // the array holds more: found only once decoded
  return absl::StrCat(
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" "
      "byte_order=\"LittleEndian\" header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n"
      "<UnstructuredGrid><Piece NumberOfPoints=\"", np, "\" NumberOfCells=\"1\">\n"
      "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"binary\">",
      absl::Base64Escape(header), absl::Base64Escape(data),
      "</DataArray></Points>\n<Cells>"
      "<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">0 1 2 3</DataArray>"
      "<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">4</DataArray>"
      "<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">10</DataArray>"
      "</Cells></Piece></UnstructuredGrid></VTKFile>\n");
}

TEST(DecodeBudget, VtuZlibBlocksPastTheLimitAreRefusedBeforeTheZeroFill) {
  const std::string vtu = VtuOfZeroBlocks(2048);  // 64 MiB claimed
  ASSERT_LT(vtu.size(), 512u << 10);
  ReadOptions ro;
  ro.max_decoded_bytes = 16 * kMiB;
  auto m = ReadMeshFromBytes(vtu, "zeros.vtu", ro);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kResourceExhausted) << m.status();
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("zeros.vtu:"));
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("zlib blocks"));
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("decoded-size limit of 16777216 bytes"));
  // Under a budget that holds it, the same file decodes (and fails later, on its content).
  ro.max_decoded_bytes = 128 * kMiB;
  auto ok = ReadMeshFromBytes(vtu, "zeros.vtu", ro);
  EXPECT_NE(ok.status().code(), absl::StatusCode::kResourceExhausted) << ok.status();
}

TEST(DecodeBudget, AppendedCompressedHeaderPastTheEndIsAnError) {
  // Appended raw data: a compression header that claims 6 blocks but the data ends after 2
  // of their sizes (the reader used to read the missing sizes past the end of its buffer).
  std::string app;
  auto word = [&](uint32_t v) { app.append(reinterpret_cast<const char*>(&v), 4); };
  word(6);
  word(1 << 15);
  word(0);
  word(10);
  word(10);
  const std::string vtu = absl::StrCat(
      "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\" "
      "compressor=\"vtkZLibDataCompressor\">\n"
      "<UnstructuredGrid><Piece NumberOfPoints=\"4\" NumberOfCells=\"1\">\n"
      "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"appended\" "
      "offset=\"0\"/></Points>\n<Cells>"
      "<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">0 1 2 3</DataArray>"
      "<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">4</DataArray>"
      "<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">10</DataArray>"
      "</Cells></Piece></UnstructuredGrid>\n<AppendedData encoding=\"raw\">_",
      app);
  // Exactly the bytes of the file: nothing after the last size, so an over-read is caught by
  // ASan in the sanitizer build.
  std::unique_ptr<char[]> exact(new char[vtu.size()]);
  std::memcpy(exact.get(), vtu.data(), vtu.size());
  auto m = ReadMeshFromBytes(absl::string_view(exact.get(), vtu.size()), "cut.vtu", {});
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << m.status();
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("runs past the end"));
}

}  // namespace
}  // namespace tetflow
