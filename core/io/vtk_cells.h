// What the two VTK readers share: turning cell arrays (connectivity, end offsets, cell types and
// an optional label array) into tets and triangles, and choosing the label array by name.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/io/formats.h"

namespace tetflow::io {

inline constexpr int kVtkTriangle = 5, kVtkTet = 10;

struct VtkCells {
  std::vector<int64_t> connectivity;
  std::vector<int64_t> offsets;  // end offset of each cell into connectivity
  std::vector<int64_t> types;
  std::vector<double> labels;    // empty when the file has no label array
  std::string label_name;
};

// Fills out->mesh tets/triangles (labels kept exactly; a label must be an integer), counting
// other cell types into out->ignored. `error(cell, what)` builds the error for a bad cell.
absl::Status AssembleVtkCells(const VtkCells& cells,
                              const std::function<absl::Status(size_t, const std::string&)>& error,
                              ParsedMesh* out);

}  // namespace tetflow::io
