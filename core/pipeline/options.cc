#include "core/pipeline/options.h"

#include <charconv>
#include <cmath>
#include <variant>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace tetflow {
namespace {

using Member = std::variant<bool ImproveOptions::*, int ImproveOptions::*,
                            double ImproveOptions::*, std::string ImproveOptions::*>;

struct Entry {
  OptionInfo info;
  Member member;
};

Entry B(std::string name, bool ImproveOptions::*m, std::string doc) {
  return {{std::move(name), OptionInfo::Type::kBool, "", 0, 1, {}, std::move(doc)}, m};
}
Entry I(std::string name, int ImproveOptions::*m, int lo, int hi, std::string doc) {
  return {{std::move(name), OptionInfo::Type::kInt, "", double(lo), double(hi), {}, std::move(doc)}, m};
}
Entry D(std::string name, double ImproveOptions::*m, double lo, double hi, std::string doc) {
  return {{std::move(name), OptionInfo::Type::kDouble, "", lo, hi, {}, std::move(doc)}, m};
}
Entry C(std::string name, std::string ImproveOptions::*m, std::vector<std::string> choices,
        std::string doc) {
  return {{std::move(name), OptionInfo::Type::kChoice, "", 0, 0, std::move(choices), std::move(doc)}, m};
}

std::string FormatValue(const ImproveOptions& o, const Member& m) {
  return std::visit(
      [&](auto ptr) -> std::string {
        const auto& v = o.*ptr;
        using T = std::decay_t<decltype(v)>;
        if constexpr (std::is_same_v<T, bool>) return v ? "true" : "false";
        else if constexpr (std::is_same_v<T, int>) return absl::StrCat(v);
        else if constexpr (std::is_same_v<T, double>) {
          char buf[32];  // shortest text that reads back to the same double
          auto r = std::to_chars(buf, buf + sizeof buf, v);
          return std::string(buf, r.ptr);
        }
        else return v;
      },
      m);
}

const std::vector<Entry>& Entries() {
  static const std::vector<Entry>* entries = [] {
    using O = ImproveOptions;
    auto* e = new std::vector<Entry>{
        C("mode", &O::mode, {"keep_vertices", "aggressive"}, "keep_vertices: the vertex count is kept and so is the numbering (fields map back by index). aggressive: after the keep_vertices rounds, aggressive_rounds rounds of vertex insertion (edge and face splits, in the interior and on interfaces: a new surface vertex on its patch, a new curve vertex on its curve, no label's volume changed) and vertex removal (edge contraction: interior vertices anywhere, a surface vertex onto a vertex of its patch, a curve vertex along its curve, corners never), chosen with the flips tet by tet, worst first, each kept only when it raises the worst tet where it acts; then the max-min step and a correction that gives every label its input volume back. Aggressive mode never ends below the mesh its keep_vertices rounds made: each target's worst term (Q / 0.3, sin(min dihedral) / sin(25 deg), sin(max dihedral) / sin(140 deg), each capped at 1) is compared, lowest first; when the rounds leave a lower one (or, all equal, a lower worst min(Q, dihedral score)), that mesh is kept instead (the final report's counter aggressive_rounds_reverted says so) and polished as in keep_vertices mode. Where tets under Q 0.3 are left, it ends with max-min steps on Q (the middle one on Q capped where a dihedral angle passes 140 deg) alternating with the targets polish, and keeps the best mesh of that sequence: the one that meets more of the three targets (the min dihedral judged against min(25 deg, the input's smallest material wedge - 0.5 deg)), then by the same comparison. Curves are faired only on staircase input in aggressive mode (on smooth mesher output the flow narrows the material wedges, which bound the min dihedral). Numbering in aggressive mode: the input vertices that survive come first, in input order, then the new vertices in the order they were made; the result's statistics give the vertex count"),
        D("max_vertex_growth", &O::max_vertex_growth, 1, 10, "aggressive mode: insertion stops when the mesh has this many times the input's vertices"),
        I("aggressive_rounds", &O::aggressive_rounds, 0, 100, "aggressive mode: at most this many rounds of insertion and removal, each followed by the max-min step and the volume correction; a round that neither raises the worst tet's targets measure by 1e-3 nor lowers the count of tets missing the targets by 2 % is the last"),
        D("aggressive_threshold", &O::aggressive_threshold, 0, 3, "aggressive mode: tets whose targets measure min(Q / 0.3, sin(min dihedral) / sin(25 deg), sin(max dihedral) / sin(140 deg)) is below this are worked on (1: the tets that miss Q 0.3, 25 deg or 140 deg)"),
        I("outer_iterations", &O::outer_iterations, 1, 1000, "rounds of geometric then topological improvement"),
        B("stop_when_stalled", &O::stop_when_stalled, "stop early when a round no longer raises the worst quality"),
        I("threads", &O::threads, 0, 1024, "worker threads, 0 = all cores; the result is the same for any count"),
        B("untangle", &O::untangle, "accept a tangled mesh (tets inverted in space, interior faces with both tets on one side) and move vertices until none is inverted before the improvement runs: interior vertices first, then surface and curve vertices within their class, corners only when nothing else can (Escobar et al.'s simultaneous untangling and smoothing). Off: a tangled mesh is refused, naming the inverted tets; a mesh written in the other orientation convention is reordered either way"),
        D("feature_angle", &O::feature_angle, 0, 180, "degrees: an interface edge whose two triangles of one patch bend more than this is a feature curve (kept sharp; dangling feature chains are pruned). 45 makes mesher noise on sampled surfaces into curves and corners (poly52_small: 1228 fixed vertices instead of its 300 label-pair corners); 70 keeps CAD and cube edges (90 deg)"),
        D("max_interface_distance", &O::max_interface_distance, 0, 10, "how far interfaces may move from the input, in input mean edge lengths (vertices are held within 0.4 of it so that the triangles between them, also after sliding along curved patches, stay within it): lower keeps interfaces tight (0.3 keeps the shared corpus within 0.3 h), higher lets fairing work harder (0.6 for staircase / voxel input)"),
        D("max_volume_change", &O::max_volume_change, 0, 0.5, "largest relative volume change allowed per label"),
        B("curve_fairing", &O::curve_fairing, "fair curves by averaged curvature flow, eqs. (2)-(5)"),
        I("curve_fairing_iterations", &O::curve_fairing_iterations, 0, 1000, "explicit Euler steps of eq. (5) per round"),
        D("curve_fairing_step", &O::curve_fairing_step, 0, 1, "time step tau of eq. (5), in units of the local edge length squared"),
        B("curve_regularization", &O::curve_regularization, "even out curve vertices by the tangential flow, eqs. (6)-(8)"),
        I("curve_regularization_iterations", &O::curve_regularization_iterations, 0, 1000, "steps of eq. (8) per round"),
        D("curve_regularization_step", &O::curve_regularization_step, 0, 1, "time step of eq. (8), relative"),
        B("patch_fairing", &O::patch_fairing, "fair patches by volume-preserving averaged mean curvature flow, eq. (14). Off by default: interfaces that are already smooth (the shared corpus) have nothing to fair, but the flow rounds what the mesher chamfered: poly52_small's box edges are cut into two or three folds of 30-45 deg, none past the feature angle, so they are no curves, and the mean curvature is largest there; meshq then measures 0.46 h (Hausdorff, at a box corner, patch (0, 39)), past the 0.3 h bound, for practically the same quality (full pipeline 13.0..158.1 deg instead of 12.9..158.5); turn it on, with a larger max_interface_distance (e.g. 0.6), for staircase / voxel or bumpy input"),
        B("staircase_detection", &O::staircase_detection, "turn patch fairing on by itself when the input's interfaces are a voxel staircase (meshes made straight from labeled images): at least 4.5 % of the interface edges inside patches (curves excepted) fold by more than 75 deg (voxel phantoms: 6.8-10 %; the shared corpus, made by CGAL, gmsh and TetGen: at most 2.7 %). How hard it fairs is bounded by max_interface_distance: 0.3 keeps interfaces tight, 0.6 lets fairing cut the steps deeper"),
        I("patch_fairing_iterations", &O::patch_fairing_iterations, 0, 1000, "explicit steps of eq. (14) per round; every move keeps the interfaces within max_interface_distance of the input, both ways, so on staircase input a larger max_interface_distance lets the fairing smooth further"),
        D("patch_fairing_step", &O::patch_fairing_step, 0, 1, "time step of eq. (14), in units of the local edge length squared"),
        B("patch_regularization", &O::patch_regularization, "regularize patch triangles by the tangential flows, eq. (16)"),
        I("patch_regularization_iterations", &O::patch_regularization_iterations, 0, 1000, "steps of eq. (16) per round"),
        D("patch_regularization_step", &O::patch_regularization_step, 0, 1, "time step of eq. (16), relative"),
        B("local_h", &O::local_h, "Remark 2: use a local target edge length h_i instead of the global h"),
        B("interior_smoothing", &O::interior_smoothing, "move interior vertices to improve their tets, §3.5"),
        I("interior_iterations", &O::interior_iterations, 0, 1000, "sweeps over interior vertices per round"),
        C("interior_objective", &O::interior_objective, {"paper", "worst", "paper+worst"}, "paper: descend eq. (17)'s energy (with the worst incident quality never lowered); worst: raise the worst quality around each vertex (max-min, Freitag & Ollivier-Gooch); paper+worst (the default): both, in that order. Measured with the geometric steps alone (topology=false, tets with Q < 0.2 / min Q): poly52_small paper 338 / 0.030, worst 267 / 0.023, paper+worst 312 / 0.026; tetgen_regions_small 1350 / 0.090, 1373 / 0.060, 1334 / 0.072: the energy spreads the gain over the neighbourhood (better min Q), the max-min step then lifts the worst; paper+worst is never far from the best of the two on either figure"),
        C("interior_measure", &O::interior_measure, {"q", "dihedral", "q+dihedral"}, "the tet quality the interior step raises: q, the Liu-Joe Q of eq. (1); dihedral, the smallest of the tet's dihedral angles scored by sin(theta) (obtuse angles warped so that 160 deg scores as 12 deg), 1 for the regular tet; q+dihedral, the smaller of the two. q is the default: with the full pipeline q+dihedral gives slightly better extreme angles (poly52_small 12.5..159.2 deg instead of 12.3..161.0, gmsh_multi_small 10.0..162.4 instead of 9.6..162.4, tetgen_regions_small 9.8..153.3 instead of 9.4..158.9) for 4-5 times the time of the step; use it when angles matter more than time"),
        B("interior_move_interface", &O::interior_move_interface, "the quality step also slides surface vertices within their patch and curve vertices along their curve (projected back onto the input interface)"),
        D("interior_target_quality", &O::interior_target_quality, 0, 1, "the quality step works on vertices whose worst incident Q is below this (1 = every vertex)"),
        D("quality_floor", &O::quality_floor, 0, 1, "fairing and regularization moves are refused when they would push a vertex's worst incident Q below min(this, its current worst)"),
        B("polish", &O::polish, "with the topology step on, after the last round, raise the worst of Q and the dihedral angles around the worst tets left: the max-min step with the q+dihedral measure (see interior_measure) on the vertices of tets scoring below polish_target, surface and curve vertices sliding as in the interior step. With the full pipeline, on (at 0.35) / off: tetgen_regions_small 12.0..153.5 / 11.3..153.6 deg, poly52_small 13.2..158.1 / 12.9..158.5, poly52_medium leaves 1 / 3 tets below 12 deg besides the input-bound one; it takes about 1 s on poly52_medium (277 k tets)"),
        B("keep_min_dihedral", &O::keep_min_dihedral, "no vertex move of the geometric steps makes the smallest dihedral angle around the vertex smaller than min(what it was, the input's smallest dihedral angle, 25 deg), nor its worst Q smaller than min(what it was, max(quality_floor, min(the input's min Q, 0.35))), so fairing a staircase (whose tets are all good) cannot bring in a worse angle than the input had, nor one under 25 deg (a perfect voxel grid's 45 deg would leave fairing no room); the topology step's operations keep the same floor; inert where the input has a dihedral angle under 1 deg (such tets have a Q far under the floor, which the guard refuses already)"),
        B("final_volume_correction", &O::final_volume_correction, "as the last step (tet meshes), give every label its input volume back: each interface patch shifted along its volume gradient (the least-squares balance over the label graph, as between fairing iterations), every move inside the interface bound and refused where it would lower its worst tet's Q below min(that Q, quality_floor); pays back what the topology step's interface operations spent of max_volume_change"),
        D("polish_target", &O::polish_target, 0, 1, "the polish works on vertices with a tet whose min(Q, dihedral score) is below this (12 and 160 deg score 0.22, 20 deg 0.34); 0.5 gains a little more (poly52_small 13.4..157.9 deg) for 8 times the time"),
        B("topology", &O::topology, "flips and edge removal, §3.6"),
        I("topology_passes", &O::topology_passes, 0, 1000, "passes of Algorithm 1 per round"),
        D("flip_threshold", &O::flip_threshold, 0, 1, "epsilon of Algorithm 1: tets with Q below it are improved by reconnection"),
        D("flip_and_smooth_threshold", &O::flip_and_smooth_threshold, 0, 1, "tets whose min(Q, dihedral score) is below this and that no single flip improves get a composite operation: a flip, edge or multi-face removal followed by moving one interior vertex of the new tets to its max-min position (0: off, the topology step then moves no vertex). 0.22 = the tets the targets judge; tetgen_regions_small: off 11.3..153.6 deg and 6 tets Q<0.2, 0.22 13.2..148.3 deg and 0 (topology 3.0 -> 3.9 s user), 0.3 13.5..156.1 and 0 (10.6 s)"),
        D("coplanar_angle", &O::coplanar_angle, 0, 30, "degrees: an interface flip may replace two triangles only when they are this close to coplanar"),
        B("edge_removal", &O::edge_removal, "remove edges by retriangulating their ring (Shewchuk)"),
        B("interface_flips", &O::interface_flips, "allow flips and edge removal on interfaces (Fig. 6)"),
    };
    const ImproveOptions defaults;
    for (Entry& x : *e) x.info.default_value = FormatValue(defaults, x.member);
    return e;
  }();
  return *entries;
}

const Entry* Find(absl::string_view name) {
  for (const Entry& e : Entries())
    if (e.info.name == name) return &e;
  return nullptr;
}

std::string Range(const OptionInfo& i) {
  switch (i.type) {
    case OptionInfo::Type::kBool: return "true or false";
    case OptionInfo::Type::kInt: return absl::StrFormat("an integer in [%g, %g]", i.min, i.max);
    case OptionInfo::Type::kDouble: return absl::StrFormat("a number in [%g, %g]", i.min, i.max);
    case OptionInfo::Type::kChoice: return absl::StrCat("one of ", absl::StrJoin(i.choices, ", "));
  }
  return "";
}

}  // namespace

const std::vector<OptionInfo>& OptionTable() {
  static const std::vector<OptionInfo>* table = [] {
    auto* t = new std::vector<OptionInfo>;
    for (const Entry& e : Entries()) t->push_back(e.info);
    return t;
  }();
  return *table;
}

absl::Status SetOption(ImproveOptions& options, absl::string_view name, absl::string_view value) {
  const Entry* e = Find(name);
  if (e == nullptr) return absl::InvalidArgumentError(absl::StrCat("unknown option '", name, "'"));
  const OptionInfo& i = e->info;
  const std::string v = absl::AsciiStrToLower(absl::StripAsciiWhitespace(value));
  auto bad = [&] {
    return absl::InvalidArgumentError(
        absl::StrCat("option '", name, "': '", value, "' is not ", Range(i)));
  };
  return std::visit(
      [&](auto ptr) -> absl::Status {
        auto& field = options.*ptr;
        using T = std::decay_t<decltype(field)>;
        if constexpr (std::is_same_v<T, bool>) {
          if (v == "true" || v == "1" || v == "yes" || v == "on") field = true;
          else if (v == "false" || v == "0" || v == "no" || v == "off") field = false;
          else return bad();
        } else if constexpr (std::is_same_v<T, int>) {
          // Parsed as a number, then range-checked, then required integral: "1e9" is refused by
          // the range check (not as unparsable, nor by an int overflow), "1e2" is 100, "2.5" no.
          double x;
          if (!absl::SimpleAtod(v, &x) || !(x >= i.min && x <= i.max) || x != std::floor(x))
            return bad();
          field = int(x);
        } else if constexpr (std::is_same_v<T, double>) {
          double x;
          if (!absl::SimpleAtod(v, &x) || !(x >= i.min && x <= i.max)) return bad();
          field = x;
        } else {
          bool ok = false;
          for (const auto& c : i.choices) ok |= (c == v);
          if (!ok) return bad();
          field = v;
        }
        return absl::OkStatus();
      },
      e->member);
}

std::string GetOption(const ImproveOptions& options, absl::string_view name) {
  const Entry* e = Find(name);
  return e ? FormatValue(options, e->member) : std::string();
}

absl::Status ValidateImproveOptions(const ImproveOptions& options) {
  for (const Entry& e : Entries()) {
    ImproveOptions copy;
    absl::Status s = SetOption(copy, e.info.name, FormatValue(options, e.member));
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace tetflow
