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
//    thread per poller and once driven from one thread over the async API;
//  - interleaved with the async runs, two baselines on the same schedule: a bare gRPC server
//    (one callback handler for every method, fixed reply of GetJob's size: gRPC's own share)
//    and raw loopback TCP to a one-thread epoll echo server (no gRPC: the floor this
//    machine's scheduler leaves), so a p99 can be read against what is possible here at all.
// Usage: api_bench [--runs=N] [--sections=upload,sdk,getjob] [--chunk_kib=1024]
//                  [--malloc_trim_threshold_mb=64 (0: glibc defaults)]
//                  [--poll_hz=10,20,50] [--poll_seconds=5]
//        (prints a table; medians over runs)
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/epoll.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <mutex>
#include <random>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/match.h"
#include "absl/strings/str_split.h"
#include "common/util/allocator.h"
#include "grpcpp/generic/async_generic_service.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "opencv2/core.hpp"
#include "opencv2/videoio.hpp"
#include "tests/integration/test_server.h"

using namespace avatar;
using namespace avatar::testing;
using Clock = std::chrono::steady_clock;

namespace {

// Pollers in every open-loop GetJob measurement (and its baselines).
constexpr int kOpenLoopPollers = 100;

// The `percent` quantile (lower, no interpolation); 0 for no samples.
double Quantile(std::vector<double> v, int percent) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() * percent / 100];
}

double Median(std::vector<double> v) { return Quantile(std::move(v), 50); }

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
  std::vector<std::vector<double>> lat(kOpenLoopPollers);
  std::vector<std::thread> ts;
  const auto start = Clock::now() + std::chrono::milliseconds(200);  // channels connect first
  for (int c = 0; c < kOpenLoopPollers; ++c) {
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

// The open-loop schedule of `pollers` pollers at `hz` each for `seconds`: poller c's i-th
// call is due at start + phase_c + i / hz (phase_c uniform in one period), sorted by time.
std::vector<std::pair<Clock::time_point, int>> OpenLoopSchedule(int pollers, double hz,
                                                                double seconds, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> phase(0, 1.0 / hz);
  const auto start = Clock::now() + std::chrono::milliseconds(50);
  const int calls = static_cast<int>(seconds * hz);
  std::vector<std::pair<Clock::time_point, int>> schedule;
  for (int c = 0; c < pollers; ++c) {
    const double ph = phase(rng);
    for (int i = 0; i < calls; ++i) {
      schedule.emplace_back(start + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(ph + i / hz)),
                            c);
    }
  }
  std::sort(schedule.begin(), schedule.end());
  return schedule;
}

struct OpenLoopResult {
  double p50 = 0, p99 = 0;            // from each call's scheduled send time
  double sent_p50 = 0, sent_p99 = 0;  // from the moment it was actually sent
  double late_p99 = 0;                // how far the sender fell behind its schedule
};

OpenLoopResult Summarise(const std::vector<double>& lat, const std::vector<double>& lat_sent,
                         const std::vector<double>& late) {
  OpenLoopResult r;
  r.p50 = Quantile(lat, 50);
  r.p99 = Quantile(lat, 99);
  r.sent_p50 = Quantile(lat_sent, 50);
  r.sent_p99 = Quantile(lat_sent, 99);
  r.late_p99 = Quantile(late, 99);
  return r;
}

// The same 100 open-loop pollers driven over gRPC's async API: 100 connections, one
// completion queue, each call sent at its scheduled time and timed to its completion. The
// load generator is two threads instead of 100, so fewer of its own wake-ups compete with
// the server for the VM's 2 vCPUs. Calls go through a generic stub (serialized request in,
// response bytes out, not parsed) so the same client code can call a bare gRPC server too.
OpenLoopResult AsyncOpenLoop(const std::string& address, const std::string& method,
                             const std::string& request, double hz, double seconds,
                             unsigned seed) {
  struct Call {
    Clock::time_point due;
    Clock::time_point sent;
    grpc::ClientContext ctx;
    grpc::ByteBuffer out;
    grpc::Status status;
    std::unique_ptr<grpc::ClientAsyncResponseReader<grpc::ByteBuffer>> reader;
  };
  std::vector<std::unique_ptr<grpc::GenericStub>> stubs;
  for (int c = 0; c < kOpenLoopPollers; ++c) {
    grpc::ChannelArguments args;
    args.SetInt("avatar.bench.client", c);  // one connection per poller
    auto channel = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
    channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(5));
    stubs.push_back(std::make_unique<grpc::GenericStub>(channel));
  }
  const auto schedule = OpenLoopSchedule(kOpenLoopPollers, hz, seconds, seed);
  // One thread sends each call at its due time (sleep_until is precise to tens of µs;
  // a completion-queue deadline is rounded to whole milliseconds); one thread reaps.
  grpc::CompletionQueue cq;
  std::vector<double> lat, lat_sent;
  lat.reserve(schedule.size());
  lat_sent.reserve(schedule.size());
  std::thread reaper([&] {
    const size_t warmup = kOpenLoopPollers * 2;  // first two rounds: connection set-up
    void* tag;
    bool ok;
    for (size_t done = 0; done < schedule.size() && cq.Next(&tag, &ok); ++done) {
      const auto end = Clock::now();
      std::unique_ptr<Call> call(static_cast<Call*>(tag));
      if (!ok || !call->status.ok()) {
        std::fprintf(stderr, "%s failed: %s\n", method.c_str(),
                     call->status.error_message().c_str());
        std::abort();
      }
      if (done >= warmup) {
        lat.push_back(std::chrono::duration<double, std::micro>(end - call->due).count());
        lat_sent.push_back(std::chrono::duration<double, std::micro>(end - call->sent).count());
      }
    }
  });
  grpc::Slice request_slice(request);
  const grpc::ByteBuffer request_buffer(&request_slice, 1);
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
    call->reader = stubs[poller]->PrepareUnaryCall(&call->ctx, method, request_buffer, &cq);
    call->reader->StartCall();
    call->reader->Finish(&call->out, &call->status, call);
  }
  reaper.join();
  cq.Shutdown();
  return Summarise(lat, lat_sent, late);
}

// A gRPC server with nothing in it but one callback handler for every method that answers
// each request with a fixed `response_bytes` payload: gRPC's own share of a GetJob, on the
// same library, API (callback) and loopback, without avatard's interceptors, auth, job
// cache or other services.
class BareGrpcServer {
 public:
  explicit BareGrpcServer(int response_bytes) : service_(response_bytes) {
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterCallbackGenericService(&service_);
    server_ = builder.BuildAndStart();
    if (server_ == nullptr || port == 0) std::abort();
    address_ = absl::StrCat("127.0.0.1:", port);
  }
  ~BareGrpcServer() { server_->Shutdown(); }
  const std::string& address() const { return address_; }

 private:
  class FixedReply : public grpc::CallbackGenericService {
   public:
    explicit FixedReply(int bytes) : reply_(std::string(static_cast<size_t>(bytes), 'x')) {}
    grpc::ServerGenericBidiReactor* CreateReactor(grpc::GenericCallbackServerContext*) override {
      return new Reactor(&reply_);
    }

   private:
    class Reactor : public grpc::ServerGenericBidiReactor {
     public:
      explicit Reactor(const grpc::Slice* reply) : reply_(reply, 1) { StartRead(&request_); }
      void OnReadDone(bool ok) override {
        if (!ok) {
          Finish(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "no request message"));
          return;
        }
        StartWriteAndFinish(&reply_, grpc::WriteOptions(), grpc::Status::OK);
      }
      void OnDone() override { delete this; }

     private:
      grpc::ByteBuffer request_;
      grpc::ByteBuffer reply_;
    };
    const grpc::Slice reply_;
  };
  FixedReply service_;
  std::unique_ptr<grpc::Server> server_;
  std::string address_;
};

// The machine's own floor for the measurement above, with no gRPC, HTTP/2 or protobuf: the
// same schedule over 100 loopback TCP connections (TCP_NODELAY) to a one-thread epoll server
// that answers each 40-byte request with `response_bytes` bytes; the same sender thread (timer
// slack 1 µs) and an epoll reaper thread. Three threads, as few as the gRPC run's load
// generator and one server poller: what is left is the kernel's and the VM's wake-up latency.
OpenLoopResult RawTcpOpenLoop(double hz, double seconds, unsigned seed, int response_bytes) {
  auto fail = [](const char* what) {
    std::perror(what);
    std::abort();
  };
  const int listener = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t addr_len = sizeof(addr);
  if (listener < 0 || bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      listen(listener, kOpenLoopPollers) != 0 ||
      getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &addr_len) != 0) {
    fail("raw tcp listener");
  }
  const int one = 1;
  std::vector<int> clients(kOpenLoopPollers), served(kOpenLoopPollers);
  const int server_ep = epoll_create1(EPOLL_CLOEXEC);
  const int client_ep = epoll_create1(EPOLL_CLOEXEC);
  for (int c = 0; c < kOpenLoopPollers; ++c) {
    clients[c] = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (connect(clients[c], reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
      fail("raw tcp connect");
    }
    served[c] = accept(listener, nullptr, nullptr);
    if (served[c] < 0) fail("raw tcp accept");
    for (int fd : {clients[c], served[c]}) {
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    }
    epoll_event sev{};
    sev.events = EPOLLIN;
    sev.data.u32 = static_cast<uint32_t>(c);
    epoll_event cev{};
    cev.events = EPOLLIN;
    cev.data.u32 = static_cast<uint32_t>(c);
    if (epoll_ctl(server_ep, EPOLL_CTL_ADD, served[c], &sev) != 0 ||
        epoll_ctl(client_ep, EPOLL_CTL_ADD, clients[c], &cev) != 0) {
      fail("raw tcp epoll_ctl");
    }
  }
  close(listener);
  constexpr int kRequestBytes = 40;
  std::atomic<bool> stop{false};
  std::thread server([&] {
    // A reply per whole request received: a late server can find two requests in one read.
    const std::string reply(static_cast<size_t>(response_bytes), 'x');
    std::vector<int> partial(kOpenLoopPollers, 0);
    std::string out;
    char buf[4096];
    epoll_event events[64];
    while (!stop.load()) {
      const int n = epoll_wait(server_ep, events, 64, 50);
      for (int i = 0; i < n; ++i) {
        const int c = static_cast<int>(events[i].data.u32);
        const ssize_t r = read(served[c], buf, sizeof(buf));
        if (r <= 0) continue;
        partial[c] += static_cast<int>(r);
        out.clear();
        for (; partial[c] >= kRequestBytes; partial[c] -= kRequestBytes) out += reply;
        if (!out.empty() && write(served[c], out.data(), out.size()) !=
                                static_cast<ssize_t>(out.size())) {
          fail("raw tcp server write");
        }
      }
    }
  });
  const auto schedule = OpenLoopSchedule(kOpenLoopPollers, hz, seconds, seed);
  // Per connection, the (due, sent) times of calls in flight, oldest first: the sender
  // appends before writing, the reaper pops one per whole reply.
  struct InFlight {
    std::mutex mu;
    std::deque<std::pair<Clock::time_point, Clock::time_point>> calls;
    int64_t received = 0;  // reaper only
  };
  std::vector<InFlight> in_flight(kOpenLoopPollers);
  std::vector<double> lat, lat_sent;
  lat.reserve(schedule.size());
  lat_sent.reserve(schedule.size());
  std::thread reaper([&] {
    const size_t warmup = kOpenLoopPollers * 2;
    char buf[65536];
    epoll_event events[64];
    size_t done = 0;
    while (done < schedule.size()) {
      const int n = epoll_wait(client_ep, events, 64, 10000);
      const auto now = Clock::now();
      if (n <= 0) {
        std::fprintf(stderr, "raw tcp reaper: no reply within 10 s (%zu of %zu done)\n", done,
                     schedule.size());
        std::abort();
      }
      for (int i = 0; i < n; ++i) {
        const int c = static_cast<int>(events[i].data.u32);
        const ssize_t r = read(clients[c], buf, sizeof(buf));
        if (r <= 0) fail("raw tcp client read");
        InFlight& f = in_flight[c];
        for (f.received += r; f.received >= response_bytes; f.received -= response_bytes) {
          std::pair<Clock::time_point, Clock::time_point> call;
          {
            std::lock_guard<std::mutex> lock(f.mu);
            call = f.calls.front();
            f.calls.pop_front();
          }
          if (done++ >= warmup) {
            lat.push_back(std::chrono::duration<double, std::micro>(now - call.first).count());
            lat_sent.push_back(
                std::chrono::duration<double, std::micro>(now - call.second).count());
          }
        }
      }
    }
  });
  prctl(PR_SET_TIMERSLACK, 1000UL, 0, 0, 0);
  std::vector<double> late;
  late.reserve(schedule.size());
  const std::string request(kRequestBytes, 'q');
  for (const auto& [due, poller] : schedule) {
    std::this_thread::sleep_until(due);
    const auto sent = Clock::now();
    {
      std::lock_guard<std::mutex> lock(in_flight[poller].mu);
      in_flight[poller].calls.emplace_back(due, sent);
    }
    late.push_back(std::chrono::duration<double, std::micro>(sent - due).count());
    if (write(clients[poller], request.data(), request.size()) != kRequestBytes) {
      fail("raw tcp client write");
    }
  }
  reaper.join();
  stop.store(true);
  server.join();
  for (int c = 0; c < kOpenLoopPollers; ++c) {
    close(clients[c]);
    close(served[c]);
  }
  close(server_ep);
  close(client_ep);
  return Summarise(lat, lat_sent, late);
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
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // each figure as soon as it is measured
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
    auto polled = client->GetJob(job->job_id());
    if (!polled.ok()) std::abort();
    const int job_bytes = static_cast<int>(polled->ByteSizeLong());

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
      // Interleaved, so all three see the same machine state: GetJob on avatard; the same
      // calls to a bare gRPC server answering with as many bytes; the same schedule over raw
      // TCP (no gRPC), the floor this machine's scheduler leaves.
      struct Series {
        std::vector<double> p50, p99, sent_p50, sent_p99, late_p99;
        std::string p99_runs;
        void Add(const OpenLoopResult& r) {
          absl::StrAppend(&p99_runs, p99.empty() ? "" : ", ", static_cast<int>(r.p99));
          p50.push_back(r.p50);
          p99.push_back(r.p99);
          sent_p50.push_back(r.sent_p50);
          sent_p99.push_back(r.sent_p99);
          late_p99.push_back(r.late_p99);
        }
        void Print(const std::string& name) const {
          std::printf("%s  median p50 %.0f us  p99 %.0f us  | from actual send p50 %.0f us  p99 "
                      "%.0f us | sender behind schedule p99 %.0f us  (p99 per run: %s us)\n",
                      name.c_str(), Median(p50), Median(p99), Median(sent_p50), Median(sent_p99),
                      Median(late_p99), p99_runs.c_str());
        }
      };
      Series getjob, bare, raw;
      v1::GetJobRequest req;
      req.set_job_id(job->job_id());
      const std::string request = req.SerializeAsString();
      BareGrpcServer bare_server(job_bytes);
      for (int r = 0; r < runs; ++r) {
        getjob.Add(AsyncOpenLoop(qserver.address(), "/avatar.v1.AvatarService/GetJob", request,
                                 hz, poll_seconds, r + 1));
        bare.Add(AsyncOpenLoop(bare_server.address(), "/bench.Bare/Reply", request, hz,
                               poll_seconds, r + 1));
        raw.Add(RawTcpOpenLoop(hz, poll_seconds, r + 1, job_bytes));
      }
      getjob.Print(absl::StrFormat("GetJob  100 pollers x %.0f Hz, async load (2 threads)", hz));
      bare.Print(absl::StrFormat("bare    100 pollers x %.0f Hz, same load, bare gRPC server, "
                                 "%d-byte reply", hz, job_bytes));
      raw.Print(absl::StrFormat("floor   100 pollers x %.0f Hz, 2 load threads, raw TCP echo of "
                                "%d bytes (epoll, no gRPC)", hz, job_bytes));
    }
  }
  return 0;
}
