// libFuzzer target: gzip input (ReadMeshFromBytes inflates it under the decoded-size budget,
// then tells the format from the content).
#include "fuzz/fuzz_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tetflow::fuzz::ReadAs(tetflow::MeshFormat::kAuto, "f.gz", data, size);
  return 0;
}
