// Streaming SHA-256 (OpenSSL EVP) with lowercase hex output; used for upload integrity and
// object-store metadata.
#ifndef AVATAR_COMMON_UTIL_SHA256_H_
#define AVATAR_COMMON_UTIL_SHA256_H_

#include <memory>
#include <string>

#include "absl/strings/string_view.h"

namespace avatar {

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;

  void Update(absl::string_view data);
  // Returns the 64-character lowercase hex digest. The object is reset afterwards.
  std::string HexDigest();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-shot helper.
std::string Sha256Hex(absl::string_view data);

}  // namespace avatar

#endif  // AVATAR_COMMON_UTIL_SHA256_H_
