#include "common/util/torch_util.h"

#include <thread>

#include "absl/strings/str_cat.h"

namespace avatar {

absl::Status TorchCall(const char* context, const std::function<void()>& fn) {
  try {
    fn();
    return absl::OkStatus();
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat(context, ": libtorch: ", e.what_without_backtrace()));
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(context, ": ", e.what()));
  }
}

void SetTorchThreads(int num_threads) {
  int n = num_threads > 0 ? num_threads : static_cast<int>(std::thread::hardware_concurrency());
  if (n < 1) n = 1;
  if (at::get_num_threads() != n) at::set_num_threads(n);
}

std::string ArchiveToBytes(torch::serialize::OutputArchive& archive) {
  std::string bytes;
  archive.save_to([&bytes](const void* data, size_t size) -> size_t {
    bytes.append(static_cast<const char*>(data), size);
    return size;
  });
  return bytes;
}

void ArchiveFromBytes(const std::string& bytes, torch::serialize::InputArchive& archive) {
  archive.load_from(bytes.data(), bytes.size());
}

}  // namespace avatar
