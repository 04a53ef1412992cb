// libFuzzer target: the gmsh reader (ReadMeshFromBytes; versions 2.2 and 4.1, ASCII and binary, by $MeshFormat).
#include "fuzz/fuzz_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tetflow::fuzz::ReadAs(tetflow::MeshFormat::kGmsh41, "f.msh", data, size);
  return 0;
}
