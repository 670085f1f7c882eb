// ValidateKey and the ObjectStore conveniences (Put/Get/DeletePrefix) shared by every backend.
#include "common/objstore/object_store.h"

#include <algorithm>

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

constexpr size_t kMaxKeyBytes = 1024;
// Get() reads in chunks of this size; large enough to amortise per-call overhead.
constexpr size_t kGetChunkBytes = 1 << 20;

bool IsKeyChar(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
         c == '.' || c == '_' || c == '=' || c == '+' || c == '-';
}

// A short, printable rendering of a (possibly hostile) key for error messages.
std::string Quoted(absl::string_view key) {
  constexpr size_t kShown = 80;
  std::string out = "\"";
  for (size_t i = 0; i < key.size() && i < kShown; ++i) {
    unsigned char c = static_cast<unsigned char>(key[i]);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20 || c >= 0x7f) {
      out += absl::StrFormat("\\x%02x", c);
    } else {
      out += static_cast<char>(c);
    }
  }
  if (key.size() > kShown) absl::StrAppend(&out, "...");
  out += "\"";
  return out;
}

std::string DescribeChar(unsigned char c) {
  if (c == ' ') return "space";
  if (c < 0x20 || c >= 0x7f) return absl::StrFormat("byte 0x%02x", c);
  return absl::StrFormat("'%c'", c);
}

}  // namespace

absl::Status ValidateKey(absl::string_view key) {
  if (key.empty()) return absl::InvalidArgumentError("invalid object key: key is empty");
  if (key.size() > kMaxKeyBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("invalid object key ", Quoted(key), ": key is ", key.size(),
                     " bytes long, the maximum is ", kMaxKeyBytes));
  }
  const size_t nul = key.find('\0');
  if (nul != absl::string_view::npos) {
    return absl::InvalidArgumentError(absl::StrCat("invalid object key ", Quoted(key),
                                                   ": contains a NUL byte at offset ", nul));
  }
  if (key[0] == '/') {
    return absl::InvalidArgumentError(absl::StrCat(
        "invalid object key ", Quoted(key), ": starts with '/' (keys are relative paths)"));
  }
  size_t start = 0;
  while (start <= key.size()) {
    size_t end = key.find('/', start);
    if (end == absl::string_view::npos) end = key.size();
    const absl::string_view segment = key.substr(start, end - start);
    if (segment.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("invalid object key ", Quoted(key), ": empty path segment at offset ",
                       start, " (\"//\" or a trailing '/')"));
    }
    if (segment == "." || segment == "..") {
      return absl::InvalidArgumentError(absl::StrCat("invalid object key ", Quoted(key),
                                                     ": path segment \"", segment,
                                                     "\" is not allowed"));
    }
    if (segment.size() >= 2 && segment[0] == '.' && segment[1] == '~') {
      return absl::InvalidArgumentError(
          absl::StrCat("invalid object key ", Quoted(key), ": path segment \"", segment,
                       "\" starts with \".~\", which is reserved for backend metadata"));
    }
    for (size_t i = 0; i < segment.size(); ++i) {
      if (!IsKeyChar(segment[i])) {
        return absl::InvalidArgumentError(absl::StrCat(
            "invalid object key ", Quoted(key), ": invalid character ",
            DescribeChar(static_cast<unsigned char>(segment[i])), " at offset ", start + i,
            " (allowed: A-Z a-z 0-9 . _ = + - and '/' between segments)"));
      }
    }
    start = end + 1;
  }
  return absl::OkStatus();
}

absl::Status ObjectNotFoundError(absl::string_view key) {
  return absl::NotFoundError(absl::StrCat("object \"", key, "\" not found"));
}

absl::Status ValidateByteRange(const ByteRange& range) {
  if (range.offset < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("byte range offset ", range.offset, " is negative"));
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> ByteRangeEnd(absl::string_view key, const ByteRange& range,
                                     int64_t size) {
  if (range.offset > size) {
    return absl::OutOfRangeError(absl::StrCat("byte range offset ", range.offset,
                                              " is past the end of object \"", key,
                                              "\" (size ", size, ")"));
  }
  return range.length < 0 ? size : std::min(size, range.offset + range.length);
}

absl::Status ValidateListArgs(absl::string_view prefix, int page_size) {
  if (page_size <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("invalid list page_size ", page_size, ": must be > 0"));
  }
  if (prefix.size() > kMaxKeyBytes) {
    return absl::InvalidArgumentError(absl::StrCat("invalid list prefix ", Quoted(prefix),
                                                   ": ", prefix.size(),
                                                   " bytes long, the maximum is ",
                                                   kMaxKeyBytes));
  }
  for (size_t i = 0; i < prefix.size(); ++i) {
    if (!IsKeyChar(prefix[i]) && prefix[i] != '/') {
      return absl::InvalidArgumentError(absl::StrCat(
          "invalid list prefix ", Quoted(prefix), ": invalid character ",
          DescribeChar(static_cast<unsigned char>(prefix[i])), " at offset ", i));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckGenerationMatch(absl::string_view key, int64_t current_generation,
                                  const WriteOptions& options) {
  if (!options.if_generation_match.has_value() ||
      current_generation == *options.if_generation_match) {
    return absl::OkStatus();
  }
  if (*options.if_generation_match == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("object ", Quoted(key), " already exists (generation ", current_generation,
                     ") but if_generation_match=0 requires that it does not"));
  }
  return absl::FailedPreconditionError(
      absl::StrCat("object ", Quoted(key), " has generation ", current_generation,
                   current_generation == 0 ? " (does not exist)" : "",
                   ", but if_generation_match=", *options.if_generation_match));
}

absl::StatusOr<ObjectInfo> ObjectStore::Put(absl::string_view key, absl::string_view data,
                                            const WriteOptions& options) {
  ASSIGN_OR_RETURN(std::unique_ptr<ObjectWriter> writer, NewWriter(key, options));
  RETURN_IF_ERROR(writer->Append(data));
  return writer->Commit();
}

absl::StatusOr<std::string> ObjectStore::Get(absl::string_view key, ByteRange range) {
  ASSIGN_OR_RETURN(std::unique_ptr<ObjectReader> reader, NewReader(key, range));
  std::string out;
  const int64_t remaining = reader->info().size - range.offset;
  if (remaining > 0) {
    out.reserve(range.length >= 0 && range.length < remaining ? range.length : remaining);
  }
  std::string chunk;
  while (true) {
    RETURN_IF_ERROR(reader->Read(kGetChunkBytes, &chunk));
    if (chunk.empty()) break;
    out.append(chunk);
  }
  return out;
}

absl::StatusOr<int64_t> ObjectStore::DeletePrefix(absl::string_view prefix) {
  // Collect first, then delete: page tokens of some backends need not survive deletion of
  // the keys they were issued for.
  std::vector<std::string> keys;
  std::string token;
  do {
    ASSIGN_OR_RETURN(ListResult page, List(prefix, 1000, token));
    for (ObjectInfo& info : page.objects) keys.push_back(std::move(info.key));
    token = std::move(page.next_page_token);
  } while (!token.empty());
  int64_t deleted = 0;
  for (const std::string& key : keys) {
    absl::Status status = Delete(key);
    if (status.ok()) {
      ++deleted;
    } else if (!absl::IsNotFound(status)) {  // deleted concurrently: not ours to count
      return Annotate(status, absl::StrCat("DeletePrefix(\"", prefix, "\")"));
    }
  }
  return deleted;
}

}  // namespace avatar
