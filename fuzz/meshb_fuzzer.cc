// libFuzzer target: the meshb reader (ReadMeshFromBytes, format kMeditBinary).
#include "fuzz/fuzz_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tetflow::fuzz::ReadAs(tetflow::MeshFormat::kMeditBinary, "f.meshb", data, size);
  return 0;
}
