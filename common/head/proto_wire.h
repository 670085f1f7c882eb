// Minimal protobuf wire-format reader (varint, fixed32/64, length-delimited), enough to read
// MediaPipe's geometry metadata without generated code or a protobuf dependency.
#ifndef AVATAR_COMMON_HEAD_PROTO_WIRE_H_
#define AVATAR_COMMON_HEAD_PROTO_WIRE_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace avatar::head {

enum class WireType : uint8_t {
  kVarint = 0,
  kFixed64 = 1,
  kLengthDelimited = 2,
  kFixed32 = 5,
};

// One field as it appears on the wire. For kLengthDelimited, `bytes` views the payload
// (a sub-message, a string or a packed repeated field); otherwise `value` holds the raw bits.
struct WireField {
  uint32_t number = 0;
  WireType type = WireType::kVarint;
  uint64_t value = 0;
  absl::string_view bytes;
};

// Iterates over the fields of one serialized message. Usage:
//   WireReader r(data); WireField f;
//   while (r.Next(&f)) { ... }
//   RETURN_IF_ERROR(r.status());
class WireReader {
 public:
  explicit WireReader(absl::string_view data) : data_(data) {}
  // Reads the next field; false at the end of the data or on malformed input (see status()).
  bool Next(WireField* field);
  const absl::Status& status() const { return status_; }

 private:
  bool ReadVarint(uint64_t* out);
  bool Fail(absl::string_view what);

  absl::string_view data_;
  size_t pos_ = 0;
  absl::Status status_;
};

// Appends the floats of a repeated float field: packed (length-delimited) or one fixed32.
absl::Status AppendFloats(const WireField& field, std::vector<float>* out);
// Appends the values of a repeated uint32 field: packed varints or one varint.
absl::Status AppendUint32s(const WireField& field, std::vector<uint32_t>* out);

}  // namespace avatar::head

#endif  // AVATAR_COMMON_HEAD_PROTO_WIRE_H_
