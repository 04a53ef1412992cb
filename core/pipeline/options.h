// Every engine option, with its default and validated range, in one table. The CLI flags, the
// gRPC API (options as name -> value) and the docs are all generated from this table, so an
// option added here is reachable everywhere.
#pragma once

#include <string>
#include "absl/strings/string_view.h"
#include <vector>

#include "absl/status/status.h"

namespace tetflow {

struct ImproveOptions {
  // --- mode: keep_vertices (the vertex count and numbering kept) | aggressive (vertices are
  // inserted and removed, also on interfaces; see the option's doc for the numbering)
  std::string mode = "keep_vertices";
  double max_vertex_growth = 1.3;  // aggressive: at most this many times the input's vertices
  int aggressive_rounds = 3;       // aggressive: rounds of insertion/removal + smoothing + flips
  double aggressive_threshold = 1.2;  // aggressive: tets below this targets measure are worked on

  // --- schedule
  int outer_iterations = 6;        // geometric + topological rounds
  bool stop_when_stalled = true;   // stop early when a round no longer improves min quality
  int threads = 0;                 // 0 = all cores; the result does not depend on it
  bool untangle = false;           // repair tangled (folded) input before improving it

  // --- interface structure (paper §2.2)
  double feature_angle = 70.0;     // degrees; sharper edges inside a patch become curves (dangling chains pruned)

  // --- fidelity: how far interfaces may move, how much volume may change
  double max_interface_distance = 0.3;  // in mean edge lengths of the input
  double max_volume_change = 1e-3;      // relative, per label

  // --- geometric steps (paper §3.1–3.5)
  bool curve_fairing = true;  // eqs. (2)-(5)
  int curve_fairing_iterations = 2;
  double curve_fairing_step = 0.1;       // tau in units of (local edge length)^2
  bool curve_regularization = true;      // eqs. (6)-(8)
  int curve_regularization_iterations = 3;
  double curve_regularization_step = 0.25;
  bool patch_fairing = false;            // eq. (14), AMCF: off by default, see the option's doc
  bool staircase_detection = true;       // patch fairing turns itself on for voxel-staircase input
  int patch_fairing_iterations = 1;
  double patch_fairing_step = 0.1;
  bool patch_regularization = true;      // eqs. (15)-(16)
  int patch_regularization_iterations = 3;
  double patch_regularization_step = 0.25;
  bool local_h = true;                   // Remark 2: local target length h_i
  bool interior_smoothing = true;        // eq. (17)
  int interior_iterations = 4;
  std::string interior_objective = "paper+worst";  // "paper" (eq. 17 energy) | "worst" (max-min Q) | "paper+worst"
  std::string interior_measure = "q";    // "q" (eq. 1) | "dihedral" | "q+dihedral": the quality the step raises
  bool interior_move_interface = true;   // the quality step also slides surface/curve vertices
  double interior_target_quality = 0.6;  // vertices whose worst incident Q is above are skipped
  double quality_floor = 0.3;            // fairing/regularization never push a vertex's worst Q below min(this, its current worst)
  bool polish = true;                    // after the rounds: max-min on min(Q, dihedral score) around the worst tets
  bool final_volume_correction = true;   // last step: every label's volume back to the input's
  bool keep_min_dihedral = true;         // no vertex move takes a tet below the input's smallest dihedral
  double polish_target = 0.35;           // ... on vertices with a tet whose min(Q, dihedral score) is below this

  // --- topological steps (paper §3.6)
  bool topology = true;
  int topology_passes = 4;
  double flip_threshold = 0.4;       // epsilon of Algorithm 1: tets with Q below are worked on
  double flip_and_smooth_threshold = 0.22;  // composites (operation + one interior vertex moved)
  double coplanar_angle = 3.0;       // degrees; interface flips only between triangles this flat
  bool edge_removal = true;
  bool interface_flips = true;
};

struct OptionInfo {
  enum class Type { kBool, kInt, kDouble, kChoice };
  std::string name;
  Type type;
  std::string default_value;
  double min = 0, max = 0;            // kInt / kDouble
  std::vector<std::string> choices;   // kChoice
  std::string doc;
};

const std::vector<OptionInfo>& OptionTable();

// Sets option `name` from text ("true"/"false"/"1"/"0", numbers, choice names). Errors name the
// option, the value and the accepted range.
absl::Status SetOption(ImproveOptions& options, absl::string_view name, absl::string_view value);
std::string GetOption(const ImproveOptions& options, absl::string_view name);
// Checks every option against its range (for options filled in by code).
absl::Status ValidateImproveOptions(const ImproveOptions& options);

}  // namespace tetflow
