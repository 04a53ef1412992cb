// The client library against an in-process fake server: chunking, retries, watch resumption
// (a dropped stream and a server restart mid-watch), fetch reassembly, tokens and errors.
#include <thread>

#include "client/cpp/lib/tetflow_client.h"
#include "fake_server.h"
#include "gtest/gtest.h"
#include "support/wait.h"

namespace tetflow::client {
namespace {

using ::tetflow::testing::FakeServer;

ConnectOptions Fast(const FakeServer& s) {
  ConnectOptions o;
  o.address = s.address();
  o.retry_seconds = 10;
  o.initial_backoff_seconds = 0.02;
  o.max_backoff_seconds = 0.2;
  o.deadline_seconds = 10;
  return o;
}

SegmentedMesh TwoTets() {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1), Vec3(1, 1, 1)};
  m.tets = {{0, 1, 2, 3}, {1, 2, 3, 4}};
  m.labels = {1, 2};
  return m;
}

TEST(ClientLib, SubmitArraysArriveWholeAcrossManySmallChunks) {
  FakeServer server;
  server.Start();
  ConnectOptions o = Fast(server);
  o.chunk_bytes = 12;  // 1 double or 3 ints per message: every array is split
  auto c = Client::Connect(o);
  ASSERT_TRUE(c.ok()) << c.status();
  SubmitOptions so;
  so.engine_options = {{"outer_iterations", "1"}};
  so.name = "two";
  auto job = (*c)->Submit(TwoTets(), so);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->job_id(), "job-1");
  auto& sub = server.state->submissions.at(0);
  EXPECT_EQ(sub.header.encoding(), v1::MESH_ENCODING_ARRAYS);
  EXPECT_EQ(sub.header.options().at("outer_iterations"), "1");
  EXPECT_EQ(sub.header.name(), "two");
  EXPECT_FALSE(sub.header.request_id().empty());
  EXPECT_EQ(sub.coordinates, (std::vector<double>{0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 1, 1}));
  EXPECT_EQ(sub.tet_vertices, (std::vector<int32_t>{0, 1, 2, 3, 1, 2, 3, 4}));
  EXPECT_EQ(sub.tet_labels, (std::vector<int32_t>{1, 2}));
  EXPECT_GT(sub.chunks, 10);
}

TEST(ClientLib, SubmitRetriesUnavailableWithOneRequestIdAndMakesOneJob) {
  FakeServer server;
  server.Start();
  server.state->fail_submits = 2;
  auto c = Client::Connect(Fast(server));
  auto job = (*c)->Submit({0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 1, 2, 3}, {7});
  ASSERT_TRUE(job.ok()) << job.status();
  ASSERT_EQ(server.state->submissions.size(), 3u);
  for (const auto& s : server.state->submissions) {
    EXPECT_EQ(s.header.request_id(), server.state->submissions[0].header.request_id());
    EXPECT_EQ(s.tet_labels, std::vector<int32_t>{7});  // the whole mesh was re-sent each time
  }
  EXPECT_EQ(server.state->jobs.size(), 1u);
}

TEST(ClientLib, InvalidArgumentIsNotRetriedAndKeepsTheServersMessage) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  SubmitOptions so;
  so.engine_options = {{"bogus", "1"}};
  auto job = (*c)->Submit(TwoTets(), so);
  ASSERT_FALSE(job.ok());
  EXPECT_EQ(job.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(job.status().message(), "unknown option 'bogus'");
  EXPECT_EQ(server.state->submissions.size(), 1u);
}

TEST(ClientLib, BadArraysAreRefusedBeforeSending) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  auto job = (*c)->Submit({0, 0, 0, 1}, {0, 1, 2, 3}, {1});
  EXPECT_EQ(job.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(server.state->submissions.empty());
}

TEST(ClientLib, TokenIsSentAsBearerAndMissingTokenIsUnauthenticated) {
  FakeServer server;
  server.state->required_token = "s3cret";
  server.Start();
  auto anon = Client::Connect(Fast(server));
  auto r = (*anon)->Submit(TwoTets());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kUnauthenticated);
  ConnectOptions o = Fast(server);
  o.token = "s3cret";
  auto c = Client::Connect(o);
  auto job = (*c)->Submit(TwoTets());
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(server.state->auth_seen.back(), "Bearer s3cret");
}

TEST(ClientLib, UnaryCallsRetryUnavailable) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  ASSERT_TRUE((*c)->Submit(TwoTets()).ok());
  server.state->fail_gets = 3;
  auto job = (*c)->GetJob("job-1");
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(server.state->fail_gets, 0);
  EXPECT_EQ((*c)->GetJob("nope").status().code(), absl::StatusCode::kNotFound);
}

TEST(ClientLib, UnreachableServerGivesUnavailableAfterTheRetryBudget) {
  ConnectOptions o;
  o.address = "127.0.0.1:1";
  o.retry_seconds = 0.3;
  o.initial_backoff_seconds = 0.05;
  auto c = Client::Connect(o);
  const auto t0 = std::chrono::steady_clock::now();
  // It gives up (a retry loop without its budget would hang: the wait fails at its deadline) ...
  auto job = testing::FinishesWithin([&] { return (*c)->GetJob("x"); },
                                     "GetJob on an unreachable server to give up");
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(job.status().code(), absl::StatusCode::kUnavailable);
  // ... and not before it spent its budget retrying (a lower bound: load only makes it longer).
  EXPECT_GE(secs, 0.25);
}

TEST(ClientLib, ListJobsFollowsPageTokens) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  for (int i = 0; i < 3; ++i) ASSERT_TRUE((*c)->Submit(TwoTets()).ok());
  auto jobs = (*c)->ListJobs();
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), 3u);  // the fake serves one job per page
  EXPECT_EQ((*jobs)[2].job_id(), "job-3");
}

TEST(ClientLib, WatchResumesBySequenceAfterADroppedStream) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  ASSERT_TRUE((*c)->Submit(TwoTets()).ok());
  server.AddState("job-1", v1::RUNNING, "started");
  for (int i = 0; i < 4; ++i) server.AddStep("job-1", "step" + std::to_string(i), 0.1 * i);
  server.AddState("job-1", v1::SUCCEEDED);
  server.state->drop_watch_after = 3;
  std::vector<int64_t> seqs;
  auto job = (*c)->Wait("job-1", [&](const v1::JobEvent& e) {
    seqs.push_back(e.sequence());
    return true;
  });
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->state(), v1::SUCCEEDED);
  EXPECT_EQ(seqs, (std::vector<int64_t>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(server.state->watch_after, (std::vector<int64_t>{0, 3}));
}

TEST(ClientLib, WatchSurvivesAServerRestartMidWatch) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  ASSERT_TRUE((*c)->Submit(TwoTets()).ok());
  server.AddState("job-1", v1::RUNNING, "started");
  server.AddStep("job-1", "input", 0.01);
  auto stream = (*c)->Watch("job-1");
  std::vector<std::string> got;
  v1::JobEvent ev;
  ASSERT_TRUE(stream->Next(&ev));
  ASSERT_TRUE(stream->Next(&ev));
  EXPECT_EQ(ev.step().step(), "input");
  // The server goes away while the watch is open, comes back 300 ms later with more events.
  std::thread restart([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    server.Stop();
    server.AddStep("job-1", "curve_fairing", 0.02);  // happened while it was down (re-queued)
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    server.Start();
    server.AddStep("job-1", "final", 0.3);
    server.AddState("job-1", v1::SUCCEEDED);
  });
  while (stream->Next(&ev)) {
    got.push_back(ev.has_step() ? ev.step().step() : StateName(ev.state_change().state()));
  }
  restart.join();
  EXPECT_TRUE(stream->status().ok()) << stream->status();
  EXPECT_EQ(got, (std::vector<std::string>{"curve_fairing", "final", "SUCCEEDED"}));
  EXPECT_EQ(stream->last_sequence(), 5);
  EXPECT_EQ(server.state->watch_after.back(), 2);  // resumed after what it had seen
}

TEST(ClientLib, WatchOfAnUnknownJobFailsWithNotFound) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  auto job = (*c)->Wait("nope");
  EXPECT_EQ(job.status().code(), absl::StatusCode::kNotFound);
}

TEST(ClientLib, FetchReassemblesArraysSplitMidPointAndMidTet) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  ASSERT_TRUE((*c)->Submit(TwoTets()).ok());
  server.AddState("job-1", v1::SUCCEEDED);
  server.state->result_coordinates = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 1, 1};
  server.state->result_tets = {0, 1, 2, 3, 1, 2, 3, 4};
  server.state->result_labels = {1, 2};
  auto r = (*c)->FetchResult("job-1");
  ASSERT_TRUE(r.ok()) << r.status();
  const SegmentedMesh want = TwoTets();
  EXPECT_EQ(r->mesh.points, want.points);
  EXPECT_EQ(r->mesh.tets, want.tets);
  EXPECT_EQ(r->mesh.labels, want.labels);
  EXPECT_EQ(r->header.tets(), 2);
  auto bytes = (*c)->FetchResultBytes("job-1", "vtu");
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  EXPECT_EQ(*bytes, "vtu:");  // format passed through, chunks joined
}

TEST(ClientLib, FetchOfAJobWithoutResultIsFailedPrecondition) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  ASSERT_TRUE((*c)->Submit(TwoTets()).ok());
  EXPECT_EQ((*c)->FetchResult("job-1").status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(ClientLib, CancelAndDelete) {
  FakeServer server;
  server.Start();
  auto c = Client::Connect(Fast(server));
  ASSERT_TRUE((*c)->Submit(TwoTets()).ok());
  auto j = (*c)->Cancel("job-1");
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->state(), v1::CANCELLED);
  EXPECT_TRUE((*c)->Delete("job-1").ok());
  EXPECT_EQ((*c)->Delete("job-1").code(), absl::StatusCode::kNotFound);
}

TEST(ClientLib, StatsRoundTripThroughTheWire) {
  QualityStats s;
  s.vertices = 5;
  s.tets = 2;
  s.q_min = 0.25;
  s.q_bins = {1, 0, 0, 1, 0};
  s.min_dihedral_below = {0, 1, 1, 2};
  s.dihedral_histogram.assign(180, 0);
  s.dihedral_histogram[70] = 12;
  s.per_label[3] = {2, 0.5};
  s.total_volume = 0.5;
  const QualityStats back = StatsFromProto(StatsToProto(s));
  EXPECT_EQ(back.vertices, 5);
  EXPECT_EQ(back.q_min, 0.25);
  EXPECT_EQ(back.q_bins, s.q_bins);
  EXPECT_EQ(back.min_dihedral_below, s.min_dihedral_below);
  EXPECT_EQ(back.dihedral_histogram, s.dihedral_histogram);
  EXPECT_EQ(back.per_label.at(3).volume, 0.5);
  EXPECT_EQ(back.total_volume, 0.5);
}

TEST(ClientLib, StateNames) {
  EXPECT_EQ(StateName(v1::RUNNING), "RUNNING");
  EXPECT_EQ(*ParseStateName("succeeded"), v1::SUCCEEDED);
  EXPECT_FALSE(ParseStateName("done").ok());
  EXPECT_TRUE(IsTerminal(v1::CANCELLED));
  EXPECT_FALSE(IsTerminal(v1::QUEUED));
}

}  // namespace
}  // namespace tetflow::client
