// API benchmarks over loopback against an in-process all-in-one server:
//  - upload throughput (MB/s) streaming 256 MiB in 1 MiB chunks, 1 client and 4 concurrent
//    clients (bytes committed to the object store, session left open);
//  - end-to-end SDK upload of a real ~200 MB video file (AvatarClient::Upload: the client's
//    sha256 pass over the file, the stream, and the server's finish: parts composed into the
//    video object with its hash check, the container probed), i.e. what a user waits for;
//  - GetJob latency p50/p99 with 1 and 100 concurrent closed-loop clients (each sends its
//    next call as soon as the last returns: the server's saturation throughput, and a
//    latency that is queueing by Little's law);
//  - GetJob latency p50/p99 with 100 open-loop pollers (each polls at a fixed rate from a
//    random phase; latency counted from the scheduled send time, so a server falling behind
//    shows up instead of slowing the pollers down: no coordinated omission), once with a
//    thread per poller and once driven from one thread over the async API.
// Usage: api_bench [--runs=N] [--sections=upload,sdk,getjob] [--chunk_kib=1024]
//                  [--malloc_trim_threshold_mb=64 (0: glibc defaults)]
//                  [--poll_hz=10,20,50] [--poll_seconds=5]
//        (prints a table; medians over runs)
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <cstdio>
#include <random>
#include <sys/prctl.h>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"
#include "absl/strings/str_split.h"
#include "common/util/allocator.h"
#include "grpcpp/grpcpp.h"
#include "opencv2/core.hpp"
#include "opencv2/videoio.hpp"
#include "tests/integration/test_server.h"

using namespace avatar;
using namespace avatar::testing;
using Clock = std::chrono::steady_clock;

namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// Streams `size` bytes into a fresh session without finishing; returns seconds.
double StreamUpload(v1::AvatarService::Stub* stub, const std::string& chunk, int64_t size) {
  grpc::ClientContext sctx;
  v1::StartUploadRequest sreq;
  sreq.set_filename("bench.bin");
  sreq.set_size_bytes(size);
  v1::Upload up;
  if (!stub->StartUpload(&sctx, sreq, &up).ok()) std::abort();
  auto t0 = Clock::now();
  grpc::ClientContext ctx;
  v1::UploadVideoResponse resp;
  auto writer = stub->UploadVideo(&ctx, &resp);
  v1::UploadVideoRequest req;
  req.set_upload_id(up.upload_id());
  for (int64_t off = 0; off < size; off += chunk.size()) {
    req.set_offset(off);
    req.set_data(chunk);
    writer->Write(req);
  }
  writer->WritesDone();
  grpc::Status st = writer->Finish();
  double s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (!st.ok() || resp.committed_bytes() != size) {
    std::fprintf(stderr, "upload failed: %s\n", st.error_message().c_str());
    std::abort();
  }
  return s;
}

// 100 pollers at `hz` each for `seconds`; returns {p50, p99} in microseconds.
std::pair<double, double> OpenLoopGetJob(const std::string& address, const std::string& job_id,
                                         double hz, double seconds, unsigned seed) {
  constexpr int kPollers = 100;
  std::vector<std::vector<double>> lat(kPollers);
  std::vector<std::thread> ts;
  const auto start = Clock::now() + std::chrono::milliseconds(200);  // channels connect first
  for (int c = 0; c < kPollers; ++c) {
    ts.emplace_back([&, c] {
      grpc::ChannelArguments args;
      args.SetInt("avatar.bench.client", c);  // one connection per poller
      auto stub = v1::AvatarService::NewStub(grpc::CreateCustomChannel(
          address, grpc::InsecureChannelCredentials(), args));
      std::mt19937 rng(seed * 1000 + c);
      const double phase = std::uniform_real_distribution<double>(0, 1.0 / hz)(rng);
      v1::GetJobRequest req;
      req.set_job_id(job_id);
      const int calls = static_cast<int>(seconds * hz);
      for (int i = 0; i < calls; ++i) {
        const auto due = start + std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(phase + i / hz));
        std::this_thread::sleep_until(due);
        grpc::ClientContext ctx;
        v1::Job out;
        if (!stub->GetJob(&ctx, req, &out).ok()) std::abort();
        lat[c].push_back(std::chrono::duration<double, std::micro>(Clock::now() - due).count());
      }
    });
  }
  for (auto& t : ts) t.join();
  std::vector<double> all;
  for (auto& l : lat) all.insert(all.end(), l.begin() + std::min<size_t>(2, l.size()), l.end());
  std::sort(all.begin(), all.end());
  return {all[all.size() / 2], all[all.size() * 99 / 100]};
}

// The same 100 open-loop pollers driven over gRPC's async API: 100 connections, one
// completion queue, each call sent at its scheduled time and timed to its completion. The
// load generator is two threads instead of 100, so fewer of its own wake-ups compete with
// the server for the VM's 2 vCPUs.
struct OpenLoopResult {
  double p50 = 0, p99 = 0;            // from each call's scheduled send time
  double sent_p50 = 0, sent_p99 = 0;  // from the moment it was actually sent
  double late_p99 = 0;                // how far the sender fell behind its schedule
};

OpenLoopResult AsyncOpenLoopGetJob(const std::string& address,
                                              const std::string& job_id, double hz,
                                              double seconds, unsigned seed) {
  constexpr int kPollers = 100;
  struct Call {
    Clock::time_point due;
    Clock::time_point sent;
    grpc::ClientContext ctx;
    v1::Job out;
    grpc::Status status;
    std::unique_ptr<grpc::ClientAsyncResponseReader<v1::Job>> reader;
  };
  std::vector<std::unique_ptr<v1::AvatarService::Stub>> stubs;
  for (int c = 0; c < kPollers; ++c) {
    grpc::ChannelArguments args;
    args.SetInt("avatar.bench.client", c);  // one connection per poller
    auto channel = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
    channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(5));
    stubs.push_back(v1::AvatarService::NewStub(channel));
  }
  // Every send time, in order: poller c's i-th call is due at start + phase_c + i / hz.
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> phase(0, 1.0 / hz);
  const auto start = Clock::now() + std::chrono::milliseconds(50);
  const int calls = static_cast<int>(seconds * hz);
  std::vector<std::pair<Clock::time_point, int>> schedule;
  for (int c = 0; c < kPollers; ++c) {
    const double ph = phase(rng);
    for (int i = 0; i < calls; ++i) {
      schedule.emplace_back(start + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(ph + i / hz)),
                            c);
    }
  }
  std::sort(schedule.begin(), schedule.end());
  // One thread sends each call at its due time (sleep_until is precise to tens of µs;
  // a completion-queue deadline is rounded to whole milliseconds); one thread reaps.
  grpc::CompletionQueue cq;
  std::vector<double> lat, lat_sent;
  lat.reserve(schedule.size());
  lat_sent.reserve(schedule.size());
  std::thread reaper([&] {
    const size_t warmup = kPollers * 2;  // first two rounds: connection set-up
    void* tag;
    bool ok;
    for (size_t done = 0; done < schedule.size() && cq.Next(&tag, &ok); ++done) {
      const auto end = Clock::now();
      std::unique_ptr<Call> call(static_cast<Call*>(tag));
      if (!ok || !call->status.ok()) std::abort();
      if (done >= warmup) {
        lat.push_back(std::chrono::duration<double, std::micro>(end - call->due).count());
        lat_sent.push_back(std::chrono::duration<double, std::micro>(end - call->sent).count());
      }
    }
  });
  v1::GetJobRequest req;
  req.set_job_id(job_id);
  // Linux lets a sleeping thread wake up to 50 µs late by default (timer slack); the sender
  // asks for 1 µs so the schedule, not the timer, decides when a call goes out.
  prctl(PR_SET_TIMERSLACK, 1000UL, 0, 0, 0);
  std::vector<double> late;  // how far behind its schedule the sender sent each call
  late.reserve(schedule.size());
  for (const auto& [due, poller] : schedule) {
    std::this_thread::sleep_until(due);
    auto* call = new Call;
    call->due = due;
    call->sent = Clock::now();
    late.push_back(std::chrono::duration<double, std::micro>(call->sent - due).count());
    call->reader = stubs[poller]->AsyncGetJob(&call->ctx, req, &cq);
    call->reader->Finish(&call->out, &call->status, call);
  }
  reaper.join();
  cq.Shutdown();
  auto quantile = [](std::vector<double>& v, int percent) {
    std::sort(v.begin(), v.end());
    return v[v.size() * percent / 100];
  };
  OpenLoopResult r;
  r.p50 = quantile(lat, 50);
  r.p99 = quantile(lat, 99);
  r.sent_p50 = quantile(lat_sent, 50);
  r.sent_p99 = quantile(lat_sent, 99);
  r.late_p99 = quantile(late, 99);
  return r;
}

// A valid MJPEG AVI of `frames` 1280x720 noise frames (noise defeats compression: ~1.6 MB a
// frame); returns its size in bytes.
int64_t WriteNoiseVideo(const std::string& path, int frames) {
  cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25,
                         cv::Size(1280, 720));
  if (!writer.isOpened()) std::abort();
  cv::Mat frame(720, 1280, CV_8UC3);
  cv::RNG rng(7);
  for (int i = 0; i < frames; ++i) {
    rng.fill(frame, cv::RNG::UNIFORM, 0, 256);
    writer.write(frame);
  }
  writer.release();
  return static_cast<int64_t>(std::filesystem::file_size(path));
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 5;
  std::vector<double> poll_hz = {10, 20, 50};
  double poll_seconds = 5;
  std::string sections = "upload,sdk,getjob";
  int chunk_kib = 1024;
  int64_t malloc_trim_mb = 64;  // avatard's default; 0 = glibc's defaults
  for (int i = 1; i < argc; ++i) {
    if (absl::StartsWith(argv[i], "--sections=")) sections = argv[i] + 11;
    if (absl::StartsWith(argv[i], "--chunk_kib=")) chunk_kib = std::atoi(argv[i] + 12);
    if (absl::StartsWith(argv[i], "--malloc_trim_threshold_mb=")) {
      malloc_trim_mb = std::atoll(argv[i] + 27);
    }
    if (absl::StartsWith(argv[i], "--runs=")) runs = std::atoi(argv[i] + 7);
    if (absl::StartsWith(argv[i], "--poll_seconds=")) poll_seconds = std::atof(argv[i] + 15);
    if (absl::StartsWith(argv[i], "--poll_hz=")) {
      poll_hz.clear();
      for (absl::string_view v : absl::StrSplit(argv[i] + 10, ',')) {
        poll_hz.push_back(std::atof(std::string(v).c_str()));
      }
    }
  }
  // The heap settings avatard applies in main() (--malloc_trim_threshold_mb).
  AllocatorOptions allocator;
  allocator.trim_threshold_bytes = malloc_trim_mb << 20;
  allocator.mmap_threshold_bytes = std::min<int64_t>(allocator.mmap_threshold_bytes,
                                                     allocator.trim_threshold_bytes);
  if (malloc_trim_mb > 0 && !ConfigureAllocator(allocator).ok()) std::abort();
  std::printf("allocator: %s\n", malloc_trim_mb > 0
                                       ? absl::StrCat("trim threshold ", malloc_trim_mb, " MiB").c_str()
                                       : "glibc defaults");
  ServerOptions o;
  o.max_upload_bytes = int64_t{8} << 30;
  TestServer server(o);
  const int64_t kSize = int64_t{256} << 20;
  std::string chunk(static_cast<size_t>(chunk_kib) << 10, '\0');
  std::mt19937 rng(1);
  for (auto& c : chunk) c = static_cast<char>(rng());

  const bool do_upload = absl::StrContains(sections, "upload");
  const bool do_getjob = absl::StrContains(sections, "getjob");
  for (int clients : {1, 4}) {
    if (!do_upload) break;
    std::vector<double> rates;
    for (int r = 0; r < runs; ++r) {
      std::vector<std::thread> ts;
      auto t0 = Clock::now();
      for (int c = 0; c < clients; ++c) {
        ts.emplace_back([&] {
          auto stub = server.NewStub();
          StreamUpload(stub.get(), chunk, kSize);
        });
      }
      for (auto& t : ts) t.join();
      double s = std::chrono::duration<double>(Clock::now() - t0).count();
      rates.push_back(clients * kSize / 1e6 / s);
    }
    std::printf("upload  clients=%-3d  median %.0f MB/s  (runs: %d x %d MiB each, %d KiB chunks)\n",
                clients, Median(rates), runs, static_cast<int>(kSize >> 20), chunk_kib);
  }

  if (absl::StrContains(sections, "sdk")) {
    TempDir dir;
    const std::string video = dir.path() + "/noise.avi";
    const int64_t bytes = WriteNoiseVideo(video, 128);
    auto client = server.NewClient();
    std::vector<double> rates;
    for (int r = 0; r < runs; ++r) {
      auto t0 = Clock::now();
      auto uploaded = client->Upload(video);
      double s = std::chrono::duration<double>(Clock::now() - t0).count();
      if (!uploaded.ok()) {
        std::fprintf(stderr, "SDK upload failed: %s\n", uploaded.status().ToString().c_str());
        std::abort();
      }
      rates.push_back(bytes / 1e6 / s);
      client->DeleteVideo(uploaded->video_id()).IgnoreError();
    }
    std::printf("upload  SDK end to end (hash, stream, finish, probe)  median %.0f MB/s  "
                "(runs: %d x %.0f MB video)\n",
                Median(rates), runs, bytes / 1e6);
  }

  // GetJob with the coordinator's job cache on (default) and off (every call reads and
  // parses the SQLite record): the baseline in the same run.
  for (bool cache : {false, true}) {
    if (!do_getjob) break;
    ServerOptions qo;
    qo.coordinator.cache_jobs = cache;
    TestServer qserver(qo);
    auto client = qserver.NewClient();
    auto video = client->Upload(TestDataPath("grid/bbaf2n.mpg"));
    if (!video.ok()) std::abort();
    auto job = client->CreateAvatar({video->video_id()}, v1::AvatarOptions());
    if (!job.ok()) std::abort();
    client->Wait(job->job_id()).IgnoreError();
    std::printf("GetJob  job cache %s\n", cache ? "on" : "off");

    for (int clients : {1, 100}) {
      std::vector<double> p50s, p99s, qps;
      for (int r = 0; r < runs; ++r) {
        const int kCalls = clients == 1 ? 2000 : 100;  // per client
        std::vector<std::vector<double>> lat(clients);
        std::vector<std::thread> ts;
        auto t0 = Clock::now();
        for (int c = 0; c < clients; ++c) {
          ts.emplace_back([&, c] {
            grpc::ChannelArguments args;
            args.SetInt("avatar.bench.client", c);  // one connection per client
            auto stub = v1::AvatarService::NewStub(grpc::CreateCustomChannel(
                qserver.address(), grpc::InsecureChannelCredentials(), args));
            v1::GetJobRequest req;
            req.set_job_id(job->job_id());
            for (int i = 0; i < kCalls; ++i) {
              grpc::ClientContext ctx;
              v1::Job out;
              auto a = Clock::now();
              if (!stub->GetJob(&ctx, req, &out).ok()) std::abort();
              lat[c].push_back(std::chrono::duration<double, std::micro>(Clock::now() - a).count());
            }
          });
        }
        for (auto& t : ts) t.join();
        double s = std::chrono::duration<double>(Clock::now() - t0).count();
        std::vector<double> all;
        for (auto& l : lat) all.insert(all.end(), l.begin() + std::min<size_t>(5, l.size()), l.end());
        std::sort(all.begin(), all.end());
        p50s.push_back(all[all.size() / 2]);
        p99s.push_back(all[all.size() * 99 / 100]);
        qps.push_back(clients * kCalls / s);
      }
      std::printf("GetJob  clients=%-3d  median p50 %.0f us  p99 %.0f us  %.0f calls/s\n", clients,
                  Median(p50s), Median(p99s), Median(qps));
    }
    for (double hz : poll_hz) {
      std::vector<double> p50s, p99s;
      for (int r = 0; r < runs; ++r) {
        auto [p50, p99] = OpenLoopGetJob(qserver.address(), job->job_id(), hz, poll_seconds, r + 1);
        p50s.push_back(p50);
        p99s.push_back(p99);
      }
      std::printf("GetJob  100 pollers x %.0f Hz (%.0f calls/s offered)  median p50 %.0f us  p99 %.0f us\n",
                  hz, 100 * hz, Median(p50s), Median(p99s));
      std::vector<double> sent_p50s, sent_p99s, late_p99s;
      p50s.clear();
      p99s.clear();
      for (int r = 0; r < runs; ++r) {
        OpenLoopResult res =
            AsyncOpenLoopGetJob(qserver.address(), job->job_id(), hz, poll_seconds, r + 1);
        p50s.push_back(res.p50);
        p99s.push_back(res.p99);
        sent_p50s.push_back(res.sent_p50);
        sent_p99s.push_back(res.sent_p99);
        late_p99s.push_back(res.late_p99);
      }
      std::printf("GetJob  100 pollers x %.0f Hz, async load (2 threads)  median p50 %.0f us  p99 %.0f us"
                  "  | from actual send p50 %.0f us  p99 %.0f us | sender behind schedule p99 %.0f us\n",
                  hz, Median(p50s), Median(p99s), Median(sent_p50s), Median(sent_p99s),
                  Median(late_p99s));
    }
  }
  return 0;
}
