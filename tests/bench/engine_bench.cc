// engine_bench [--name=value ...] [--out=DIR] FILE...: runs Improve() on each file and prints one
// line per step plus a before/after summary with seconds per step and in total.
#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "core/interfaces/interface_structure.h"
#include "core/interfaces/staircase.h"
#include "core/io/mesh_io.h"
#include "core/quality/tet_quality.h"
#include <algorithm>
#include "core/pipeline/pipeline.h"

int main(int argc, char** argv) {
  using namespace tetflow;
  ImproveOptions options;
  std::string out_dir;
  bool json = false;
  int dump_worst = 0;
  bool staircase = false;  // print the staircase measure of each input for several fold angles
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) == 0) {
      const auto eq = a.find('=');
      const std::string name = a.substr(2, eq == std::string::npos ? std::string::npos : eq - 2);
      const std::string value = eq == std::string::npos ? "true" : a.substr(eq + 1);
      if (name == "out") { out_dir = value; continue; }
      if (name == "json") { json = true; continue; }
      if (name == "dump-worst") { dump_worst = std::stoi(value); continue; }
      if (name == "staircase") { staircase = true; continue; }
      if (auto s = SetOption(options, name, value); !s.ok()) {
        std::fprintf(stderr, "engine_bench: %s\n", std::string(s.message()).c_str());
        return 2;
      }
    } else {
      files.push_back(a);
    }
  }
  int failures = 0;
  for (const std::string& f : files) {
    const auto t0 = std::chrono::steady_clock::now();
    auto mesh = ReadMesh(f);
    if (!mesh.ok()) {
      std::fprintf(stderr, "%s\n", std::string(mesh.status().message()).c_str());
      ++failures;
      continue;
    }
    const double read_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("== %s  (%zu vertices, %zu tets, %zu triangles; read %.2fs)\n", f.c_str(),
                mesh->points.size(), mesh->tets.size(), mesh->triangles.size(), read_s);
    if (staircase && !mesh->tets.empty()) {
      auto nb = BuildTetNeighbors(*mesh);
      auto iface = BuildInterfaceStructure(*mesh, *nb, options.feature_angle);
      std::printf("   staircase: folded patch edges");
      for (double a : {30.0, 45.0, 60.0, 75.0, 85.0})
        std::printf("  >%g deg %.4f", a, MeasureStaircase(mesh->points, *iface, a).fraction());
      std::printf("\n");
      continue;
    }
    std::map<std::string, double> per_step;
    auto r = Improve(*mesh, options, [&](const StepReport& s) {
      per_step[s.step] += s.step_seconds;
      if (json) std::cout << StepReportToJson(s).dump() << "\n";
      else std::printf("%s\n", StepReportOneLine(s).c_str());
      std::fflush(stdout);
    });
    if (!r.ok()) {
      std::fprintf(stderr, "%s: %s\n", f.c_str(), std::string(r.status().message()).c_str());
      ++failures;
      continue;
    }
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("-- before: %s\n-- after:  %s\n-- seconds per step:", StatsOneLine(r->initial).c_str(),
                StatsOneLine(r->final).c_str());
    for (auto [k, v] : per_step) std::printf(" %s %.2f", k.c_str(), v);
    std::printf("\n-- total %.2fs (incl. read)\n", total);
    if (dump_worst > 0 && !mesh->tets.empty()) {
      // The worst tets after improvement, with the class of each vertex (I interior, S surface,
      // C curve, F fixed) in the structure of the input.
      auto nb = BuildTetNeighbors(*mesh);
      auto iface = BuildInterfaceStructure(*mesh, *nb, options.feature_angle);
      std::vector<std::pair<double, size_t>> q;
      for (size_t t = 0; t < mesh->tets.size(); ++t) q.push_back({TetQ(*mesh, t), t});
      std::sort(q.begin(), q.end());
      for (int i = 0; i < dump_worst && i < int(q.size()); ++i) {
        const Tet& tv = mesh->tets[q[i].second];
        std::printf("   worst %2d: Q %.4f label %d  ", i, q[i].first, mesh->labels[q[i].second]);
        const auto dm = DihedralMinMax(mesh->points[tv[0]], mesh->points[tv[1]], mesh->points[tv[2]], mesh->points[tv[3]]);
        for (int32_t v : tv) std::printf("%c%d ", "ISCF"[int(iface->vertex_class[v])], v);
        std::printf(" dihedral %.1f..%.1f\n", dm.min * 180 / M_PI, dm.max * 180 / M_PI);
      }
      // Tets with Q < 0.2 by how many of their vertices are on interfaces (surface, curve or
      // fixed), and how many of those have all their interface vertices fixed.
      int64_t by_iface[5] = {0, 0, 0, 0, 0};
      for (size_t t = 0; t < mesh->tets.size(); ++t) {
        if (!(TetQ(*mesh, t) < 0.2)) continue;
        int k = 0;
        for (int32_t v : mesh->tets[t]) k += iface->vertex_class[v] != VertexClass::kInterior;
        ++by_iface[k];
      }
      std::printf("   Q<0.2 tets by interface vertices: 0:%ld 1:%ld 2:%ld 3:%ld 4:%ld\n", by_iface[0], by_iface[1],
                  by_iface[2], by_iface[3], by_iface[4]);
      int64_t cls[4] = {0, 0, 0, 0};
      for (auto c : iface->vertex_class) cls[int(c)]++;
      std::printf("   classes: interior %ld surface %ld curve %ld fixed %ld; patches %zu curves %zu\n", cls[0], cls[1], cls[2], cls[3], iface->patches.size(), iface->curves.size());
    }
    if (!out_dir.empty()) {
      std::string base = f.substr(f.find_last_of('/') + 1);
      base = base.substr(0, base.find('.'));
      const std::string out = out_dir + "/" + base + (mesh->is_surface_only() ? "_surface" : "") + ".mesh";
      if (auto s = WriteMesh(*mesh, out); !s.ok()) {
        std::fprintf(stderr, "%s\n", std::string(s.message()).c_str());
        ++failures;
      } else {
        std::printf("-- wrote %s\n", out.c_str());
      }
    }
  }
  return failures ? 1 : 0;
}
