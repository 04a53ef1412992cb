// tetflow-server as a child process of a test: started with its arguments, its stdout read for
// the "listening on ADDR" line within kWaitLimit, stopped by a signal and reaped within it too.
#pragma once

#include <sys/resource.h>
#include <sys/types.h>

#include <string>
#include <vector>

namespace tetflow::testing {

class ServerProcess {
 public:
  // How the child is set up before exec.
  struct Launch {
    rlim_t file_size_limit = 0;  // RLIMIT_FSIZE in bytes (a full disk), when > 0
    std::string stderr_path;     // appends the server's stderr there, when not empty
  };

  explicit ServerProcess(std::string binary) : binary_(std::move(binary)) {}
  ~ServerProcess();  // SIGKILL when still running
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Starts the server and waits (bounded by kWaitLimit) for its "listening on ADDR" line. False,
  // with a test failure when the wait ran out, if it exited or printed no such line.
  bool Start(const std::vector<std::string>& args, const Launch& launch);
  bool Start(const std::vector<std::string>& args) { return Start(args, Launch{}); }
  // The exit status (or -signal). A process that does not exit within the wait limit is a
  // failure (with a message), then killed. -1 when no server is running.
  int Wait();
  // Sends `sig`, then Wait(). -1 when no server is running (nothing is sent).
  int Signal(int sig);
  // Whether it is still running (an exit found here is kept for Wait).
  bool Alive();
  // The number of entries in /proc/PID/fd (descriptor leaks), 0 when not running.
  int OpenFds() const;
  const std::string& address() const { return address_; }

 private:
  const std::string binary_;
  pid_t pid_ = -1;
  int out_ = -1;  // kept open until Wait(): the server's later stdout lines must not hit EPIPE
  std::string address_;
  bool exited_ = false;  // reaped by Alive(), its status in exit_status_
  int exit_status_ = 0;
};

}  // namespace tetflow::testing
