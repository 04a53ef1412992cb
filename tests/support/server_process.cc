#include "support/server_process.h"

#include <dirent.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "support/wait.h"

namespace tetflow::testing {

bool ServerProcess::Start(const std::vector<std::string>& args, const Launch& launch) {
  int out[2];
  if (pipe(out) != 0) return false;
  // Everything the child needs is made before fork: it only calls async-signal-safe functions.
  std::vector<std::string> words = {binary_};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  pid_ = fork();
  if (pid_ == 0) {
    dup2(out[1], 1);
    close(out[0]);
    close(out[1]);
    if (!launch.stderr_path.empty()) {
      const int fd = open(launch.stderr_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
      if (fd >= 0) dup2(fd, 2), close(fd);
    }
    if (launch.file_size_limit > 0) {
      const rlimit r{launch.file_size_limit, launch.file_size_limit};
      setrlimit(RLIMIT_FSIZE, &r);
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(out[1]);
  if (pid_ < 0) {
    close(out[0]);
    return false;
  }
  out_ = out[0];
  const auto until = std::chrono::steady_clock::now() + kWaitLimit;
  std::string text;
  for (;;) {
    const size_t nl = text.find('\n');
    if (nl != std::string::npos) {
      const std::string l = text.substr(0, nl);
      text.erase(0, nl + 1);
      if (absl::StartsWith(l, "listening on ")) {
        address_ = l.substr(13);
        while (!address_.empty() && address_.back() == '\r') address_.pop_back();
        return true;
      }
      continue;
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now());
    pollfd p{out_, POLLIN, 0};
    if (left.count() <= 0 || poll(&p, 1, int(left.count())) <= 0) {
      ADD_FAILURE() << binary_ << " printed no 'listening on' line within " << kWaitLimit.count() << " s";
      return false;
    }
    char buf[256];
    const ssize_t n = read(out_, buf, sizeof buf);
    if (n <= 0) return false;  // exited before serving
    text.append(buf, size_t(n));
  }
}

int ServerProcess::Wait() {
  if (pid_ <= 0) return -1;
  int st = exit_status_;
  const ::testing::AssertionResult exited =
      WaitFor([&] { return exited_ || waitpid(pid_, &st, WNOHANG) == pid_; },
              absl::StrCat(binary_, " (pid ", pid_, ") to exit"), kWaitLimit, std::chrono::milliseconds(10));
  EXPECT_TRUE(exited);
  if (!exited) {
    kill(pid_, SIGKILL);
    waitpid(pid_, &st, 0);
  }
  pid_ = -1;
  exited_ = false;
  if (out_ >= 0) close(out_);
  out_ = -1;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -WTERMSIG(st);
}

int ServerProcess::Signal(int sig) {
  if (pid_ <= 0) return -1;  // kill(-1, sig) would signal every process we may signal
  if (!exited_) kill(pid_, sig);
  return Wait();
}

bool ServerProcess::Alive() {
  if (pid_ <= 0 || exited_) return false;
  // waitpid, not kill(pid, 0): an exited child that is not reaped yet still takes signals.
  if (waitpid(pid_, &exit_status_, WNOHANG) == pid_) exited_ = true;
  return !exited_;
}

int ServerProcess::OpenFds() const {
  int n = 0;
  if (pid_ <= 0) return 0;
  if (DIR* d = opendir(absl::StrCat("/proc/", pid_, "/fd").c_str())) {
    while (readdir(d)) ++n;
    closedir(d);
  }
  return n;
}

ServerProcess::~ServerProcess() { Signal(SIGKILL); }

}  // namespace tetflow::testing
