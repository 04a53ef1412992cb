// `tetflow VERB ...`: dispatches to the verbs registered by the cmd_*.cc files.
#include <cstdio>
#include <iostream>

#include "client/cpp/cli/command.h"

namespace tetflow::cli {

std::map<std::string, Command>& Registry() {
  static auto* r = new std::map<std::string, Command>;
  return *r;
}

bool ParsedArgs::has(const std::string& name) const {
  for (const auto& [k, v] : flags)
    if (k == name) return true;
  return false;
}

std::string ParsedArgs::get(const std::string& name, const std::string& fallback) const {
  std::string out = fallback;
  for (const auto& [k, v] : flags)
    if (k == name) out = v;  // the last one wins
  return out;
}

ParsedArgs ParseArgs(const std::vector<std::string>& args,
                     const std::vector<std::string>& boolean_flags) {
  ParsedArgs p;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.size() > 2 && a.rfind("--", 0) == 0) {
      const size_t eq = a.find('=');
      if (eq != std::string::npos) {
        p.flags.emplace_back(a.substr(2, eq - 2), a.substr(eq + 1));
        continue;
      }
      const std::string name = a.substr(2);
      bool is_bool = false;
      for (const auto& b : boolean_flags) is_bool |= (b == name);
      if (!is_bool && i + 1 < args.size() && args[i + 1].rfind("--", 0) != 0) {
        p.flags.emplace_back(name, args[++i]);
      } else {
        p.flags.emplace_back(name, "true");
      }
    } else {
      p.positional.push_back(a);
    }
  }
  return p;
}

namespace {
void PrintUsage(std::FILE* out) {
  std::fprintf(out, "usage: tetflow VERB [arguments]\n\nverbs:\n");
  for (const auto& [name, c] : Registry())
    std::fprintf(out, "  %-44s %s\n", c.usage.c_str(), c.summary.c_str());
  std::fprintf(out, "\n`tetflow VERB --help` for a verb's options.\n");
}
}  // namespace

}  // namespace tetflow::cli

int main(int argc, char** argv) {
  using namespace tetflow::cli;
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    PrintUsage(argc < 2 ? stderr : stdout);
    return argc < 2 ? kUsage : kOk;
  }
  auto it = Registry().find(argv[1]);
  if (it == Registry().end()) {
    std::fprintf(stderr, "tetflow: unknown verb '%s'\n\n", argv[1]);
    PrintUsage(stderr);
    return kUsage;
  }
  std::vector<std::string> args(argv + 2, argv + argc);
  try {
    return it->second.run(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tetflow %s: internal error: %s\n", argv[1], e.what());
    return kInternal;
  }
}
