// The verb registry of the `tetflow` command line: each cmd_*.cc registers its verbs with
// TETFLOW_REGISTER_COMMAND, and main() dispatches on argv[1].
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

namespace tetflow::cli {

// Exit codes shared by every verb.
enum ExitCode : int {
  kOk = 0,
  kUsage = 2,        // bad command line
  kBadInput = 3,     // the input mesh or an option is invalid
  kIoError = 4,      // a file could not be read or written
  kServerError = 5,  // the server could not be reached or answered with an error
  kJobFailed = 6,    // the job failed
  kJobCancelled = 7, // the job was cancelled
  kInternal = 10,
};

struct Command {
  std::string name;
  std::string usage;    // one line: "stats FILE [--json]"
  std::string summary;  // one line
  std::function<int(const std::vector<std::string>& args)> run;  // args after the verb
};

std::map<std::string, Command>& Registry();

struct Registrar {
  explicit Registrar(Command c) { Registry()[c.name] = std::move(c); }
};

// Parsed "--name=value", "--name value" and "--flag" arguments plus positionals. A flag listed in
// `boolean_flags` never takes the next argument as its value.
struct ParsedArgs {
  std::vector<std::string> positional;
  std::vector<std::pair<std::string, std::string>> flags;  // in order
  bool has(const std::string& name) const;
  std::string get(const std::string& name, const std::string& fallback = "") const;
};
ParsedArgs ParseArgs(const std::vector<std::string>& args,
                     const std::vector<std::string>& boolean_flags = {});

}  // namespace tetflow::cli

#define TETFLOW_CONCAT_INNER(a, b) a##b
#define TETFLOW_CONCAT(a, b) TETFLOW_CONCAT_INNER(a, b)
#define TETFLOW_REGISTER_COMMAND(...) \
  static ::tetflow::cli::Registrar TETFLOW_CONCAT(tetflow_cmd_, __LINE__)(::tetflow::cli::Command{__VA_ARGS__})
