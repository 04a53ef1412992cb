// libFuzzer target: the medit reader (ReadMeshFromBytes, format kMedit).
#include "fuzz/fuzz_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tetflow::fuzz::ReadAs(tetflow::MeshFormat::kMedit, "f.mesh", data, size);
  return 0;
}
