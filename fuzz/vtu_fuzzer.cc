// libFuzzer target: the vtu reader (ReadMeshFromBytes, format kVtu).
#include "fuzz/fuzz_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tetflow::fuzz::ReadAs(tetflow::MeshFormat::kVtu, "f.vtu", data, size);
  return 0;
}
