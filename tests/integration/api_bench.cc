// API benchmarks over loopback against an in-process all-in-one server:
//  - upload throughput (MB/s) streaming a 256 MiB file in 1 MiB chunks, 1 client and 4
//    concurrent clients (bytes committed; finishing adds a hash+copy pass, reported apart);
//  - GetJob latency p50/p99 with 1 and 100 concurrent clients.
// Usage: api_bench [--runs=N]   (prints a table; medians over runs)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"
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

}  // namespace

int main(int argc, char** argv) {
  int runs = 5;
  for (int i = 1; i < argc; ++i) {
    if (absl::StartsWith(argv[i], "--runs=")) runs = std::atoi(argv[i] + 7);
  }
  ServerOptions o;
  o.max_upload_bytes = int64_t{8} << 30;
  TestServer server(o);
  const int64_t kSize = int64_t{256} << 20;
  std::string chunk(1 << 20, '\0');
  std::mt19937 rng(1);
  for (auto& c : chunk) c = static_cast<char>(rng());

  for (int clients : {1, 4}) {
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
    std::printf("upload  clients=%-3d  median %.0f MB/s  (runs: %d x %d MiB each)\n", clients,
                Median(rates), runs, static_cast<int>(kSize >> 20));
  }

  // GetJob with the coordinator's job cache on (default) and off (every call reads and
  // parses the SQLite record): the baseline in the same run.
  for (bool cache : {false, true}) {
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
  }
  return 0;
}
