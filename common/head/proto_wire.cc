#include "common/head/proto_wire.h"

#include <cstring>

#include "absl/strings/str_cat.h"

namespace avatar::head {

bool WireReader::Fail(absl::string_view what) {
  status_ = absl::InvalidArgumentError(
      absl::StrCat("malformed protobuf at byte ", pos_, ": ", what));
  return false;
}

bool WireReader::ReadVarint(uint64_t* out) {
  uint64_t result = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (pos_ >= data_.size()) return Fail("truncated varint");
    const uint8_t byte = static_cast<uint8_t>(data_[pos_++]);
    result |= static_cast<uint64_t>(byte & 0x7f) << shift;
    if ((byte & 0x80) == 0) {
      *out = result;
      return true;
    }
  }
  return Fail("varint longer than 10 bytes");
}

bool WireReader::Next(WireField* field) {
  if (!status_.ok() || pos_ >= data_.size()) return false;
  uint64_t key = 0;
  if (!ReadVarint(&key)) return false;
  field->number = static_cast<uint32_t>(key >> 3);
  if (field->number == 0) return Fail("field number 0");
  field->bytes = absl::string_view();
  field->value = 0;
  switch (key & 7) {
    case 0:
      field->type = WireType::kVarint;
      return ReadVarint(&field->value);
    case 1:
      field->type = WireType::kFixed64;
      if (data_.size() - pos_ < 8) return Fail("truncated fixed64");
      std::memcpy(&field->value, data_.data() + pos_, 8);  // little-endian hosts only
      pos_ += 8;
      return true;
    case 2: {
      field->type = WireType::kLengthDelimited;
      uint64_t len = 0;
      if (!ReadVarint(&len)) return false;
      if (len > data_.size() - pos_) return Fail("length-delimited field past end of data");
      field->bytes = data_.substr(pos_, len);
      pos_ += len;
      return true;
    }
    case 5: {
      field->type = WireType::kFixed32;
      if (data_.size() - pos_ < 4) return Fail("truncated fixed32");
      uint32_t v = 0;
      std::memcpy(&v, data_.data() + pos_, 4);
      field->value = v;
      pos_ += 4;
      return true;
    }
    default:
      return Fail(absl::StrCat("unsupported wire type ", key & 7));
  }
}

absl::Status AppendFloats(const WireField& field, std::vector<float>* out) {
  if (field.type == WireType::kFixed32) {
    float f;
    const uint32_t bits = static_cast<uint32_t>(field.value);
    std::memcpy(&f, &bits, 4);
    out->push_back(f);
    return absl::OkStatus();
  }
  if (field.type != WireType::kLengthDelimited || field.bytes.size() % 4 != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("field ", field.number, " is not a repeated float"));
  }
  const size_t n = field.bytes.size() / 4;
  const size_t old = out->size();
  out->resize(old + n);
  std::memcpy(out->data() + old, field.bytes.data(), n * 4);
  return absl::OkStatus();
}

absl::Status AppendUint32s(const WireField& field, std::vector<uint32_t>* out) {
  if (field.type == WireType::kVarint) {
    if (field.value > 0xffffffffull) {
      return absl::InvalidArgumentError(
          absl::StrCat("field ", field.number, " value does not fit uint32"));
    }
    out->push_back(static_cast<uint32_t>(field.value));
    return absl::OkStatus();
  }
  if (field.type != WireType::kLengthDelimited) {
    return absl::InvalidArgumentError(
        absl::StrCat("field ", field.number, " is not a repeated uint32"));
  }
  // Packed varints: reuse the reader by framing each as field 1 varint is not possible, so
  // decode directly.
  size_t pos = 0;
  const absl::string_view b = field.bytes;
  while (pos < b.size()) {
    uint64_t v = 0;
    int shift = 0;
    while (true) {
      if (pos >= b.size() || shift >= 64) {
        return absl::InvalidArgumentError(
            absl::StrCat("truncated packed varint in field ", field.number));
      }
      const uint8_t byte = static_cast<uint8_t>(b[pos++]);
      v |= static_cast<uint64_t>(byte & 0x7f) << shift;
      shift += 7;
      if ((byte & 0x80) == 0) break;
    }
    out->push_back(static_cast<uint32_t>(v));
  }
  return absl::OkStatus();
}

}  // namespace avatar::head
