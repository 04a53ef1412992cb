// libFuzzer target: the vtk reader (ReadMeshFromBytes, format kVtk).
#include "fuzz/fuzz_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tetflow::fuzz::ReadAs(tetflow::MeshFormat::kVtk, "f.vtk", data, size);
  return 0;
}
