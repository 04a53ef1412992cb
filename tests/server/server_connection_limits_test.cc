// The server's gRPC connection limits hold (ServerConfig: max_concurrent_streams, max_threads,
// max_connection_idle, max_connection_age, keepalive, ping policing, submit_idle for fetches),
// each set small here: calls beyond a connection's stream cap wait while other connections are
// served; calls beyond the thread quota are refused RESOURCE_EXHAUSTED instead of piling up; an
// idle connection, an old one, one that pings too often and one that answers no ping are closed
// by the server; an unread fetch is cancelled. Every wait has a deadline; ~17 s in all.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include "server/server.h"
#include "server_test_util.h"
#include "support/test_support.h"

namespace tetflow::server {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

class ConnectionLimits : public ::testing::Test {
 protected:
  void StartServer(ServerConfig c) {
    c.listen = "127.0.0.1:0";
    c.data_dir = testing::TempDir();
    c.jobs.log = false;
    auto s = StartWithEngine(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
  }
  void TearDown() override {
    for (auto& c : held_ctx_) c->TryCancel();
    for (auto& w : held_) w->Finish().ok();
    held_.clear();
    if (server_) server_->Shutdown(absl::ZeroDuration());
  }
  // A channel with a connection of its own (no subchannel shared with other channels).
  std::shared_ptr<grpc::Channel> Channel(grpc::ChannelArguments args = {}) {
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    auto ch = grpc::CreateCustomChannel(server_->address(), grpc::InsecureChannelCredentials(), args);
    EXPECT_TRUE(ch->WaitForConnected(std::chrono::system_clock::now() + 10s));
    return ch;
  }
  // A GetJob of an unknown id: NOT_FOUND when served, within `timeout`.
  static grpc::Status Get(grpc::Channel& ch, std::chrono::milliseconds timeout) {
    auto stub = v1::Tetflow::NewStub(std::shared_ptr<grpc::Channel>(&ch, [](grpc::Channel*) {}));
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + timeout);
    v1::GetJobRequest r;
    r.set_job_id("j0000000000000000");
    v1::Job j;
    return stub->GetJob(&ctx, r, &j);
  }
  // Opens a submit on `ch` that sends its header and then waits: it holds a stream and a server
  // thread until cancelled. Returns whether the header was written (the call is open).
  bool HoldSubmit(const std::shared_ptr<grpc::Channel>& ch) {
    stubs_.push_back(v1::Tetflow::NewStub(ch));
    held_ctx_.push_back(testing::Ctx("", 30));
    held_.push_back(stubs_.back()->SubmitJob(held_ctx_.back().get(), &held_resp_));
    v1::SubmitJobRequest h;
    h.mutable_header()->set_encoding(v1::MESH_ENCODING_ARRAYS);
    return held_.back()->Write(h);
  }
  // Waits until the channel leaves READY (the server closed the connection), up to `limit`.
  static bool LeavesReady(grpc::Channel& ch, std::chrono::seconds limit) {
    const auto until = std::chrono::system_clock::now() + limit;
    while (std::chrono::system_clock::now() < until) {
      const grpc_connectivity_state s = ch.GetState(false);
      if (s != GRPC_CHANNEL_READY) return true;
      ch.WaitForStateChange(s, until);
    }
    return ch.GetState(false) != GRPC_CHANNEL_READY;
  }

  std::unique_ptr<TetflowServer> server_;
  std::vector<std::unique_ptr<v1::Tetflow::Stub>> stubs_;
  std::vector<std::unique_ptr<grpc::ClientContext>> held_ctx_;
  std::vector<std::unique_ptr<grpc::ClientWriter<v1::SubmitJobRequest>>> held_;
  v1::Job held_resp_;
};

TEST_F(ConnectionLimits, CallsBeyondTheStreamCapWaitWhileOtherConnectionsAreServed) {
  ServerConfig c;
  c.max_concurrent_streams = 2;
  StartServer(c);
  auto busy = Channel();
  ASSERT_TRUE(HoldSubmit(busy));
  ASSERT_TRUE(HoldSubmit(busy));
  // A third call on that connection waits for a free stream: it is not served in 1 s...
  EXPECT_EQ(Get(*busy, 1000ms).error_code(), grpc::DEADLINE_EXCEEDED);
  // ...while another connection is served at once.
  auto other = Channel();
  EXPECT_EQ(Get(*other, 5000ms).error_code(), grpc::NOT_FOUND);
  // A stream freed, the waiting call goes through.
  std::thread release([&] {
    std::this_thread::sleep_for(300ms);
    held_ctx_[0]->TryCancel();
  });
  const auto t0 = Clock::now();
  EXPECT_EQ(Get(*busy, 10000ms).error_code(), grpc::NOT_FOUND);
  EXPECT_GE(Clock::now() - t0, 250ms) << "served before a stream was free: the cap did not hold";
  release.join();
}

TEST_F(ConnectionLimits, CallsBeyondTheThreadQuotaAreRefusedAndServedOnceThreadsAreFree) {
  ServerConfig c;
  c.max_threads = 4;
  StartServer(c);
  // Each held submit keeps a server thread blocked in its read; beyond the quota gRPC refuses
  // the call (RESOURCE_EXHAUSTED) rather than queueing it without bound.
  std::vector<std::shared_ptr<grpc::Channel>> chans;
  for (int i = 0; i < 3; ++i) chans.push_back(Channel());
  for (int i = 0; i < 12; ++i) HoldSubmit(chans[i % chans.size()]);
  int refused = 0, waiting = 0;
  for (int i = 0; i < 6; ++i) {
    const grpc::Status s = Get(*chans[i % chans.size()], 2000ms);
    if (s.error_code() == grpc::RESOURCE_EXHAUSTED) ++refused;
    if (s.error_code() == grpc::DEADLINE_EXCEEDED) ++waiting;
  }
  EXPECT_GT(refused, 0) << "no call refused at max_threads 4 with 12 calls held";
  EXPECT_EQ(waiting, 0) << "calls hung instead of being refused";
  for (auto& ctx : held_ctx_) ctx->TryCancel();
  for (auto& w : held_) w->Finish().ok();
  held_.clear();
  // Threads free again: served (a few tries: the held calls' threads return one by one).
  grpc::Status s;
  for (auto until = Clock::now() + 10s; Clock::now() < until; std::this_thread::sleep_for(50ms))
    if ((s = Get(*chans[0], 2000ms)).error_code() == grpc::NOT_FOUND) break;
  EXPECT_EQ(s.error_code(), grpc::NOT_FOUND) << s.error_message();
}

TEST_F(ConnectionLimits, AnIdleConnectionIsClosed) {
  ServerConfig c;
  c.max_connection_idle_seconds = 1;
  StartServer(c);
  auto ch = Channel();
  ASSERT_EQ(Get(*ch, 5000ms).error_code(), grpc::NOT_FOUND);
  ASSERT_EQ(ch->GetState(false), GRPC_CHANNEL_READY);
  const auto t0 = Clock::now();
  EXPECT_TRUE(LeavesReady(*ch, 5s)) << "an idle connection was kept past max_connection_idle 1 s";
  EXPECT_GE(Clock::now() - t0, 500ms);
  // The client reconnects for its next call.
  EXPECT_EQ(Get(*ch, 5000ms).error_code(), grpc::NOT_FOUND);
}

TEST_F(ConnectionLimits, AnOldConnectionIsRecycledAndTheNextCallReconnects) {
  ServerConfig c;
  c.max_connection_age_seconds = 1;
  StartServer(c);
  auto ch = Channel();
  // An open call: the connection is not idle; the server still ends it after about 1 s.
  ASSERT_TRUE(HoldSubmit(ch));
  EXPECT_TRUE(LeavesReady(*ch, 5s)) << "a connection outlived max_connection_age 1 s by 4 s";
  // The open call goes on in the grace period; a new call takes a new connection.
  v1::SubmitJobRequest empty;
  empty.mutable_chunk();
  EXPECT_TRUE(held_.back()->Write(empty));
  EXPECT_EQ(Get(*ch, 5000ms).error_code(), grpc::NOT_FOUND);
}

TEST_F(ConnectionLimits, AClientThatPingsTooOftenIsDisconnectedAQuietOneIsNot) {
  ServerConfig c;  // defaults: pings closer than 10 s apart without data are strikes, 3 allowed
  StartServer(c);
  grpc::ChannelArguments pinging;
  pinging.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 100);
  pinging.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  pinging.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  pinging.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  auto flood = Channel(pinging);
  auto quiet = Channel();
  ASSERT_EQ(Get(*flood, 5000ms).error_code(), grpc::NOT_FOUND);
  ASSERT_EQ(Get(*quiet, 5000ms).error_code(), grpc::NOT_FOUND);
  EXPECT_TRUE(LeavesReady(*flood, 5s)) << "a client pinging every 100 ms kept its connection";
  EXPECT_EQ(quiet->GetState(false), GRPC_CHANNEL_READY) << "a quiet connection was closed";
  EXPECT_EQ(Get(*quiet, 5000ms).error_code(), grpc::NOT_FOUND);
}

// A peer that opens an HTTP/2 connection (preface and SETTINGS) and then answers nothing, as a
// frozen client would: the server's keepalive ping goes unanswered and the server closes the
// connection after keepalive + keepalive_timeout. Returns the seconds until the server closed
// it, or -1 when it was still open after `limit_s`; `pings`: the PING frames it sent.
double SecondsUntilClosed(int port, double limit_s, int* pings) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(uint16_t(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -2;
  }
  static const char kPreface[] = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
  static const unsigned char kSettings[9] = {0, 0, 0, 4, 0, 0, 0, 0, 0};  // empty SETTINGS
  ::send(fd, kPreface, sizeof kPreface - 1, MSG_NOSIGNAL);
  ::send(fd, kSettings, sizeof kSettings, MSG_NOSIGNAL);
  const auto t0 = Clock::now();
  double closed = -1;
  char buf[4096];
  std::string in;  // the server's frames: 9-byte header (length 24 bits, type, flags, stream)
  size_t at = 0;
  *pings = 0;
  for (;;) {
    const double left = limit_s - std::chrono::duration<double>(Clock::now() - t0).count();
    if (left <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, int(left * 1000) + 1) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);  // read (the server's frames), never answer
    if (n <= 0) {
      closed = std::chrono::duration<double>(Clock::now() - t0).count();
      break;
    }
    in.append(buf, size_t(n));
    while (at + 9 <= in.size()) {
      const auto b = [&](size_t i) { return size_t(static_cast<unsigned char>(in[at + i])); };
      const size_t len = (b(0) << 16) | (b(1) << 8) | b(2);
      if (at + 9 + len > in.size()) break;
      if (b(3) == 6 && (b(4) & 1) == 0) ++*pings;  // PING, not an ACK
      at += 9 + len;
    }
  }
  ::close(fd);
  return closed;
}

TEST_F(ConnectionLimits, AFrozenPeerIsDroppedWhenItsKeepalivePingGoesUnanswered) {
  ServerConfig c;
  c.keepalive_seconds = 1;
  c.keepalive_timeout_seconds = 1;
  StartServer(c);
  int pings = 0;
  const double s = SecondsUntilClosed(server_->port(), 6, &pings);
  EXPECT_GT(s, 0.5) << "closed at once: not the keepalive";
  EXPECT_LT(s, 5.0) << "a peer that answers no ping was kept (-1: still open after 6 s)";
  EXPECT_GE(pings, 1) << "closed without a keepalive ping";
  // With keepalive off the same peer is kept (the test's control).
  server_->Shutdown(absl::ZeroDuration());
  ServerConfig off;
  off.keepalive_seconds = 0;
  StartServer(off);
  EXPECT_EQ(SecondsUntilClosed(server_->port(), 2.5, &pings), -1);
  EXPECT_EQ(pings, 0);
}

TEST_F(ConnectionLimits, AFetchThatIsNotReadIsCancelledAfterTheIdleLimit) {
  ServerConfig c;
  c.submit_idle_seconds = 1;
  StartServer(c);
  // Without BDP probing the client's stream window stays at 64 KiB: what it does not read stays
  // on the server.
  grpc::ChannelArguments no_bdp;
  no_bdp.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  auto ch = Channel(no_bdp);
  auto stub = v1::Tetflow::NewStub(ch);
  testing::SubmitArgs a;
  a.options = {{"outer_iterations", "1"}, {"threads", "1"}, {"topology", "false"}};
  v1::Job j;
  ASSERT_TRUE(testing::SubmitMesh(*stub, testing::CubeGrid(16), a, &j).ok());
  ASSERT_EQ(testing::WaitTerminal(*stub, j.job_id(), 60).state(), v1::SUCCEEDED);
  auto fetch = [&](std::chrono::milliseconds wait, int64_t* got, int64_t* total) {
    auto ctx = testing::Ctx("", 30);
    v1::FetchResultRequest r;
    r.set_job_id(j.job_id());
    r.set_encoding(v1::MESH_ENCODING_FILE);
    r.set_format("mesh");
    r.set_chunk_bytes(16 << 10);
    auto reader = stub->FetchResult(ctx.get(), r);
    std::this_thread::sleep_for(wait);
    v1::FetchResultResponse m;
    *got = *total = 0;
    while (reader->Read(&m)) {
      if (m.has_header()) *total = m.header().total_bytes();
      if (m.has_chunk()) *got += int64_t(m.chunk().file_data().size());
    }
    return reader->Finish();
  };
  int64_t got = 0, total = 0;
  // Read nothing for 3 s: the server let go after 1 s (the client then finds the stream ended).
  const grpc::Status idle = fetch(3000ms, &got, &total);
  EXPECT_FALSE(idle.ok()) << "a fetch unread for 3 s was held to its end (" << got << " bytes)";
  EXPECT_LT(got, total);
  // A client that reads gets it all.
  const grpc::Status read = fetch(0ms, &got, &total);
  ASSERT_TRUE(read.ok()) << read.error_message();
  EXPECT_GT(total, 8 << 16) << "the result is too small to fill the stream's window";
  EXPECT_EQ(got, total);
}

}  // namespace
}  // namespace tetflow::server
