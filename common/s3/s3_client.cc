#include "common/s3/s3_client.h"

#include <curl/curl.h>
#include <openssl/hmac.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <cstdlib>
#include <mutex>
#include <utility>
#include <vector>

#include "absl/random/random.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "common/util/sha256.h"
#include "common/util/status_macros.h"

namespace avatar::s3 {
namespace {

constexpr char kEmptySha256[] =
    "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855";

std::string Hex(const unsigned char* d, size_t n) {
  static const char* kDigits = "0123456789abcdef";
  std::string out(2 * n, '0');
  for (size_t i = 0; i < n; ++i) {
    out[2 * i] = kDigits[d[i] >> 4];
    out[2 * i + 1] = kDigits[d[i] & 15];
  }
  return out;
}

// host[:port] of an endpoint ("http://127.0.0.1:4568" -> "127.0.0.1:4568").
std::string HostOf(const std::string& endpoint) {
  absl::string_view e = endpoint;
  if (!absl::ConsumePrefix(&e, "https://")) absl::ConsumePrefix(&e, "http://");
  return std::string(e.substr(0, e.find('/')));
}

// Text between <tag> and </tag> in an S3 error body, or "".
std::string XmlField(const std::string& xml, absl::string_view tag) {
  const std::string open = absl::StrCat("<", tag, ">"), close = absl::StrCat("</", tag, ">");
  const size_t a = xml.find(open);
  if (a == std::string::npos) return "";
  const size_t b = xml.find(close, a);
  if (b == std::string::npos) return "";
  return xml.substr(a + open.size(), b - a - open.size());
}

// XML text with its five predefined entities (and numeric ones) replaced.
std::string XmlUnescape(absl::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '&') {
      out.push_back(s[i]);
      continue;
    }
    const size_t end = s.find(';', i);
    if (end == absl::string_view::npos) {
      absl::StrAppend(&out, s.substr(i));
      break;
    }
    const absl::string_view entity = s.substr(i + 1, end - i - 1);
    if (entity == "amp") out.push_back('&');
    else if (entity == "lt") out.push_back('<');
    else if (entity == "gt") out.push_back('>');
    else if (entity == "quot") out.push_back('"');
    else if (entity == "apos") out.push_back('\'');
    else if (!entity.empty() && entity[0] == '#') {
      // Numeric: &#N; or &#xH; (code points below 128: keys here are ASCII or escaped).
      absl::string_view digits = entity.substr(1);
      const bool hex = absl::ConsumePrefix(&digits, "x");
      const long v = std::strtol(std::string(digits).c_str(), nullptr, hex ? 16 : 10);
      if (v > 0 && v < 128) out.push_back(static_cast<char>(v));
    } else {
      absl::StrAppend(&out, s.substr(i, end - i + 1));
    }
    i = end;
  }
  return out;
}

// XML text with &, <, >, " and ' as entities.
std::string XmlEscape(absl::string_view s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out.push_back(c);
    }
  }
  return out;
}

struct Body {
  absl::string_view data;
  int64_t size = 0;
  int64_t sent = 0;
};

size_t ReadBody(char* out, size_t size, size_t n, void* user) {
  Body* b = static_cast<Body*>(user);
  const size_t want = size * n;
  const size_t left = static_cast<size_t>(b->size - b->sent);
  const size_t k = std::min(want, left);
  std::memcpy(out, b->data.data() + b->sent, k);
  b->sent += static_cast<int64_t>(k);
  return k;
}

// curl rewinds the body when it must resend it (a reused connection that turned out closed).
int SeekBody(void* user, curl_off_t offset, int origin) {
  Body* b = static_cast<Body*>(user);
  if (origin != SEEK_SET || offset < 0 || offset > b->size) return CURL_SEEKFUNC_FAIL;
  b->sent = offset;
  return CURL_SEEKFUNC_OK;
}

size_t WriteBody(char* in, size_t size, size_t n, void* user) {
  static_cast<std::string*>(user)->append(in, size * n);
  return size * n;
}

// Keeps the ETag response header's value (quotes included, as Complete sends it back).
size_t ReadHeader(char* in, size_t size, size_t n, void* user) {
  absl::string_view line(in, size * n);
  if (absl::StartsWithIgnoreCase(line, "etag:")) {
    line.remove_prefix(5);
    *static_cast<std::string*>(user) = std::string(absl::StripAsciiWhitespace(line));
  }
  return size * n;
}

std::string AmzDate(absl::Time now) {
  const time_t t = absl::ToTimeT(now);
  tm utc;
  gmtime_r(&t, &utc);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y%m%dT%H%M%SZ", &utc);
  return buf;
}

}  // namespace

std::string HmacSha256(absl::string_view key, absl::string_view data) {
  unsigned char d[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  HMAC(EVP_sha256(), key.data(), static_cast<int>(key.size()),
       reinterpret_cast<const unsigned char*>(data.data()), data.size(), d, &n);
  return std::string(reinterpret_cast<char*>(d), n);
}

namespace {

// RFC 3986 percent-encoding of everything but the unreserved characters (and '/' in paths),
// as SigV4 signs it.
std::string UriEncode(absl::string_view text, bool keep_slash) {
  std::string out;
  for (unsigned char c : text) {
    if ((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
        c == '-' || c == '.' || c == '_' || c == '~' || (keep_slash && c == '/')) {
      out.push_back(static_cast<char>(c));
    } else {
      absl::StrAppend(&out, "%", absl::string_view(&"0123456789ABCDEF"[c >> 4], 1),
                      absl::string_view(&"0123456789ABCDEF"[c & 15], 1));
    }
  }
  return out;
}

}  // namespace

std::string UriEncodePath(absl::string_view path) { return UriEncode(path, true); }

std::string CanonicalQuery(std::vector<std::pair<std::string, std::string>> params) {
  for (auto& [name, value] : params) {
    name = UriEncode(name, false);
    value = UriEncode(value, false);
  }
  std::sort(params.begin(), params.end());
  std::string out;
  for (const auto& [name, value] : params) {
    absl::StrAppend(&out, out.empty() ? "" : "&", name, "=", value);
  }
  return out;
}

std::string SigV4Authorization(const SigV4Request& r) {
  const std::string day = r.amz_date.substr(0, 8);
  std::string canonical_headers = absl::StrCat("host:", r.host, "\n");
  std::string signed_headers = "host";
  if (!r.range.empty()) {
    absl::StrAppend(&canonical_headers, "range:", r.range, "\n");
    absl::StrAppend(&signed_headers, ";range");
  }
  absl::StrAppend(&canonical_headers, "x-amz-content-sha256:", r.payload_sha256, "\n",
                  "x-amz-date:", r.amz_date, "\n");
  absl::StrAppend(&signed_headers, ";x-amz-content-sha256;x-amz-date");
  // Method, path, query, headers, signed header names, payload digest.
  const std::string canonical = absl::StrCat(r.method, "\n", r.encoded_path, "\n",
                                             r.canonical_query, "\n",
                                             canonical_headers, "\n", signed_headers, "\n",
                                             r.payload_sha256);
  const std::string scope = absl::StrCat(day, "/", r.region, "/s3/aws4_request");
  const std::string to_sign =
      absl::StrCat("AWS4-HMAC-SHA256\n", r.amz_date, "\n", scope, "\n", Sha256Hex(canonical));
  std::string key = HmacSha256(absl::StrCat("AWS4", r.secret_access_key), day);
  key = HmacSha256(key, r.region);
  key = HmacSha256(key, "s3");
  key = HmacSha256(key, "aws4_request");
  const std::string signature = HmacSha256(key, to_sign);
  return absl::StrCat(
      "AWS4-HMAC-SHA256 Credential=", r.access_key_id, "/", scope,
      ", SignedHeaders=", signed_headers, ", Signature=",
      Hex(reinterpret_cast<const unsigned char*>(signature.data()), signature.size()));
}

absl::Status S3ClientOptions::Validate() const {
  if (!absl::StartsWith(endpoint, "http://") && !absl::StartsWith(endpoint, "https://")) {
    return absl::InvalidArgumentError(absl::StrCat(
        "S3 endpoint \"", endpoint, "\" must start with http:// or https://"));
  }
  if (HostOf(endpoint).empty()) {
    return absl::InvalidArgumentError(absl::StrCat("S3 endpoint \"", endpoint, "\" has no host"));
  }
  // Bucket names: 3-63 lowercase letters, digits, '-' and '.'.
  bool ok = bucket.size() >= 3 && bucket.size() <= 63;
  for (char c : bucket) ok &= (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '.';
  if (!ok) {
    return absl::InvalidArgumentError(absl::StrCat(
        "S3 bucket \"", bucket, "\" must be 3-63 lowercase letters, digits, '-' or '.'"));
  }
  if (region.empty()) return absl::InvalidArgumentError("S3 region is empty");
  if (connect_timeout_s < 1 || request_timeout_s < 1) {
    return absl::InvalidArgumentError("S3 timeouts must be >= 1 s");
  }
  if (max_attempts < 1 || !(retry_base_s >= 0) || !(retry_max_s >= retry_base_s)) {
    return absl::InvalidArgumentError(
        "S3 retries: max_attempts must be >= 1 and 0 <= retry_base_s <= retry_max_s");
  }
  return absl::OkStatus();
}

struct S3Client::Handles {
  absl::Mutex mu;
  std::vector<CURL*> idle ABSL_GUARDED_BY(mu);
  ~Handles() {
    absl::MutexLock lock(&mu);
    for (CURL* h : idle) curl_easy_cleanup(h);
  }
  CURL* Take() {
    {
      absl::MutexLock lock(&mu);
      if (!idle.empty()) {
        CURL* h = idle.back();
        idle.pop_back();
        curl_easy_reset(h);  // keeps the connection cache
        return h;
      }
    }
    return curl_easy_init();
  }
  void Give(CURL* h) {
    absl::MutexLock lock(&mu);
    idle.push_back(h);
  }
};

S3Client::S3Client(S3ClientOptions options)
    : options_(std::move(options)), handles_(std::make_unique<Handles>()) {}
S3Client::~S3Client() = default;

absl::StatusOr<std::unique_ptr<S3Client>> S3Client::Create(const S3ClientOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  S3ClientOptions o = options;
  if (o.access_key_id.empty()) {
    if (const char* v = std::getenv("AWS_ACCESS_KEY_ID")) o.access_key_id = v;
  }
  if (o.secret_access_key.empty()) {
    if (const char* v = std::getenv("AWS_SECRET_ACCESS_KEY")) o.secret_access_key = v;
  }
  if (o.access_key_id.empty() || o.secret_access_key.empty()) {
    return absl::InvalidArgumentError(
        "S3 credentials missing: set the access key id and secret (or AWS_ACCESS_KEY_ID and "
        "AWS_SECRET_ACCESS_KEY)");
  }
  static std::once_flag once;
  std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
  return std::unique_ptr<S3Client>(new S3Client(std::move(o)));
}

struct S3Client::Call {
  std::string method;
  std::string path;  // "/bucket/key", not yet encoded
  std::string payload_sha256 = kEmptySha256;
  Body* body = nullptr;
  std::string range;  // "bytes=a-b" or ""
  long* http_code = nullptr;  // if set, receives the response's HTTP status
  std::string* etag = nullptr;  // if set, receives the response's ETag header
  std::vector<std::pair<std::string, std::string>> query;  // not yet encoded
};

namespace {

// The request's status: curl failures are UNAVAILABLE (or DEADLINE_EXCEEDED), HTTP errors
// are mapped from S3's status and error code.
absl::Status HttpStatus(long http, const std::string& body, absl::string_view what) {
  if (http >= 200 && http < 300) return absl::OkStatus();
  const std::string code = XmlField(body, "Code");
  const std::string message =
      absl::StrCat(what, ": HTTP ", http, code.empty() ? "" : " ", code,
                   XmlField(body, "Message").empty() ? "" : ": ", XmlField(body, "Message"));
  switch (http) {
    case 400: return absl::InvalidArgumentError(message);
    case 401:
    case 403: return absl::PermissionDeniedError(message);
    case 404: return absl::NotFoundError(message);
    case 409: return absl::FailedPreconditionError(message);
    case 412: return absl::FailedPreconditionError(message);
    case 416: return absl::OutOfRangeError(message);
    case 429:
    case 500:
    case 502:
    case 503:
    case 504: return absl::UnavailableError(message);
    default: return absl::InternalError(message);
  }
}

}  // namespace

namespace {

// One signed request; fills *response_body.
absl::Status Perform(const S3ClientOptions& o, CURL* h, const S3Client::Call& call,
                     std::string* response_body, absl::string_view what) {
  const std::string host = HostOf(o.endpoint);
  const std::string date = AmzDate(absl::Now());
  const std::string encoded = UriEncodePath(call.path);
  const std::string query = CanonicalQuery(call.query);
  const std::string auth = absl::StrCat(
      "Authorization: ",
      SigV4Authorization({call.method, host, encoded, query, call.range, call.payload_sha256,
                          date, o.region, o.access_key_id, o.secret_access_key}));

  curl_slist* headers = nullptr;
  headers = curl_slist_append(headers, absl::StrCat("Host: ", host).c_str());
  headers = curl_slist_append(headers, absl::StrCat("x-amz-date: ", date).c_str());
  headers = curl_slist_append(headers,
                              absl::StrCat("x-amz-content-sha256: ", call.payload_sha256).c_str());
  headers = curl_slist_append(headers, auth.c_str());
  headers = curl_slist_append(headers, "Expect:");
  if (!call.range.empty()) {
    headers = curl_slist_append(headers, absl::StrCat("Range: ", call.range).c_str());
  }
  if (call.method == "POST") {
    headers = curl_slist_append(headers, "Content-Type: application/xml");
  }
  const std::string url = absl::StrCat(o.endpoint, encoded, query.empty() ? "" : "?", query);
  curl_easy_setopt(h, CURLOPT_URL, url.c_str());
  curl_easy_setopt(h, CURLOPT_HTTPHEADER, headers);
  curl_easy_setopt(h, CURLOPT_CONNECTTIMEOUT, static_cast<long>(o.connect_timeout_s));
  curl_easy_setopt(h, CURLOPT_TIMEOUT, static_cast<long>(o.request_timeout_s));
  curl_easy_setopt(h, CURLOPT_NOSIGNAL, 1L);
  curl_easy_setopt(h, CURLOPT_WRITEFUNCTION, WriteBody);
  curl_easy_setopt(h, CURLOPT_WRITEDATA, response_body);
  if (call.method == "PUT") {
    curl_easy_setopt(h, CURLOPT_UPLOAD, 1L);
    curl_easy_setopt(h, CURLOPT_READFUNCTION, ReadBody);
    curl_easy_setopt(h, CURLOPT_READDATA, call.body);
    curl_easy_setopt(h, CURLOPT_SEEKFUNCTION, SeekBody);
    curl_easy_setopt(h, CURLOPT_SEEKDATA, call.body);
    curl_easy_setopt(h, CURLOPT_INFILESIZE_LARGE,
                     static_cast<curl_off_t>(call.body ? call.body->size : 0));
  } else if (call.method == "POST") {
    curl_easy_setopt(h, CURLOPT_POST, 1L);
    curl_easy_setopt(h, CURLOPT_POSTFIELDS, call.body ? call.body->data.data() : "");
    curl_easy_setopt(h, CURLOPT_POSTFIELDSIZE_LARGE,
                     static_cast<curl_off_t>(call.body ? call.body->size : 0));
  } else if (call.method == "DELETE") {
    curl_easy_setopt(h, CURLOPT_CUSTOMREQUEST, "DELETE");
  }
  if (call.etag != nullptr) {
    curl_easy_setopt(h, CURLOPT_HEADERFUNCTION, ReadHeader);
    curl_easy_setopt(h, CURLOPT_HEADERDATA, call.etag);
  }
  char error[CURL_ERROR_SIZE] = {0};
  curl_easy_setopt(h, CURLOPT_ERRORBUFFER, error);
  const CURLcode rc = curl_easy_perform(h);
  curl_slist_free_all(headers);
  if (rc != CURLE_OK) {
    const std::string message = absl::StrCat(what, ": S3 at ", o.endpoint, ": ",
                                             error[0] ? error : curl_easy_strerror(rc));
    if (rc == CURLE_OPERATION_TIMEDOUT) return absl::DeadlineExceededError(message);
    return absl::UnavailableError(message);
  }
  long http = 0;
  curl_easy_getinfo(h, CURLINFO_RESPONSE_CODE, &http);
  if (call.http_code != nullptr) *call.http_code = http;
  return HttpStatus(http, *response_body, what);
}

}  // namespace

absl::Status S3Client::Run(const Call& call, std::string* response_body,
                           absl::string_view what, int* attempts) {
  absl::Status s;
  int attempt = 1;
  for (;; ++attempt) {
    CURL* h = handles_->Take();
    if (h == nullptr) return absl::ResourceExhaustedError("curl_easy_init failed");
    response_body->clear();
    if (call.body != nullptr) call.body->sent = 0;
    if (call.etag != nullptr) call.etag->clear();
    s = Perform(options_, h, call, response_body, what);
    handles_->Give(h);
    if (s.ok() || !absl::IsUnavailable(s) || attempt >= options_.max_attempts) break;
    const double backoff =
        std::min(options_.retry_max_s, options_.retry_base_s * std::pow(2.0, attempt - 1));
    thread_local absl::BitGen jitter;
    absl::SleepFor(absl::Seconds(backoff * absl::Uniform(jitter, 0.5, 1.0)));
  }
  if (attempts != nullptr) *attempts = attempt;
  if (!s.ok() && attempt > 1) {
    return absl::Status(s.code(), absl::StrCat(s.message(), " (", attempt, " attempts)"));
  }
  return s;
}

absl::Status S3Client::Put(absl::string_view key, absl::string_view data,
                           absl::string_view sha256_hex) {
  Body body;
  body.data = data;
  body.size = static_cast<int64_t>(data.size());
  Call call{"PUT", absl::StrCat("/", options_.bucket, "/", key), std::string(sha256_hex), &body};
  std::string response;
  absl::Status s = Run(call, &response, absl::StrCat("putting ", key));
  return s;
}

absl::StatusOr<std::string> S3Client::CreateMultipartUpload(absl::string_view key) {
  Call call{"POST", absl::StrCat("/", options_.bucket, "/", key)};
  call.query = {{"uploads", ""}};
  std::string response;
  const std::string what = absl::StrCat("starting a multipart upload of ", key);
  RETURN_IF_ERROR(Run(call, &response, what));
  std::string id = XmlUnescape(XmlField(response, "UploadId"));
  if (id.empty()) return absl::InternalError(absl::StrCat(what, ": no UploadId in the answer"));
  return id;
}

absl::StatusOr<std::string> S3Client::UploadPart(absl::string_view key,
                                                 absl::string_view upload_id, int part_number,
                                                 absl::string_view data,
                                                 absl::string_view sha256_hex) {
  const std::string what = absl::StrCat("uploading part ", part_number, " of ", key);
  if (part_number < 1 || part_number > kMaxMultipartParts) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": part numbers are 1..", kMaxMultipartParts));
  }
  Body body;
  body.data = data;
  body.size = static_cast<int64_t>(data.size());
  Call call{"PUT", absl::StrCat("/", options_.bucket, "/", key), std::string(sha256_hex), &body};
  call.query = {{"partNumber", absl::StrCat(part_number)}, {"uploadId", std::string(upload_id)}};
  std::string etag;
  call.etag = &etag;
  std::string response;
  RETURN_IF_ERROR(Run(call, &response, what));
  if (etag.empty()) return absl::InternalError(absl::StrCat(what, ": no ETag in the answer"));
  return etag;
}

absl::Status S3Client::CompleteMultipartUpload(absl::string_view key,
                                               absl::string_view upload_id,
                                               const std::vector<std::string>& etags) {
  const std::string what = absl::StrCat("completing the multipart upload of ", key);
  if (etags.empty()) return absl::InvalidArgumentError(absl::StrCat(what, ": no parts"));
  std::string xml = "<CompleteMultipartUpload>";
  for (size_t i = 0; i < etags.size(); ++i) {
    absl::StrAppend(&xml, "<Part><PartNumber>", i + 1, "</PartNumber><ETag>",
                    XmlEscape(etags[i]), "</ETag></Part>");
  }
  xml += "</CompleteMultipartUpload>";
  Body body;
  body.data = xml;
  body.size = static_cast<int64_t>(xml.size());
  Call call{"POST", absl::StrCat("/", options_.bucket, "/", key), Sha256Hex(xml), &body};
  call.query = {{"uploadId", std::string(upload_id)}};
  std::string response;
  int attempts = 0;
  absl::Status sent = Run(call, &response, what, &attempts);
  if (attempts > 1 && absl::IsNotFound(sent) &&
      absl::StrContains(sent.message(), "NoSuchUpload")) {
    // An earlier attempt may have assembled it and lost the reply: then the object is there.
    if (Get(key, 0, 1).ok()) return absl::OkStatus();
  }
  RETURN_IF_ERROR(sent);
  if (response.find("<CompleteMultipartUploadResult") == std::string::npos) {
    const std::string code = XmlField(response, "Code");
    return absl::InternalError(absl::StrCat(
        what, ": the server did not assemble it", code.empty() ? "" : ": ", code,
        XmlField(response, "Message").empty() ? "" : ": ", XmlField(response, "Message")));
  }
  return absl::OkStatus();
}

absl::Status S3Client::AbortMultipartUpload(absl::string_view key, absl::string_view upload_id) {
  Call call{"DELETE", absl::StrCat("/", options_.bucket, "/", key)};
  call.query = {{"uploadId", std::string(upload_id)}};
  std::string response;
  absl::Status s =
      Run(call, &response, absl::StrCat("aborting the multipart upload of ", key));
  if (absl::IsNotFound(s)) return absl::OkStatus();  // NoSuchUpload: already gone
  return s;
}

absl::StatusOr<std::string> S3Client::Get(absl::string_view key, int64_t offset,
                                          int64_t length) {
  if (length == 0) return std::string();
  Call call{"GET", absl::StrCat("/", options_.bucket, "/", key)};
  if (offset > 0 || length > 0) {
    call.range = length > 0 ? absl::StrCat("bytes=", offset, "-", offset + length - 1)
                            : absl::StrCat("bytes=", offset, "-");
  }
  long http = 0;
  call.http_code = &http;
  std::string body;
  absl::Status s = Run(call, &body, absl::StrCat("getting ", key));
  if (!s.ok()) return s;
  // 200 to a ranged GET: a server that ignores Range sent the whole object.
  if (!call.range.empty() && http == 200) {
    if (offset > static_cast<int64_t>(body.size())) {
      return absl::OutOfRangeError(absl::StrCat("getting ", key, ": offset ", offset,
                                                " is past its ", body.size(), " bytes"));
    }
    body = length < 0 ? body.substr(offset) : body.substr(offset, length);
  }
  return body;
}


absl::StatusOr<ListPage> S3Client::List(absl::string_view prefix, absl::string_view token,
                                        int max_keys) {
  if (max_keys < 1 || max_keys > 1000) {
    return absl::InvalidArgumentError("S3 list: max_keys must be in 1..1000");
  }
  Call call{"GET", absl::StrCat("/", options_.bucket)};
  call.query = {{"list-type", "2"}, {"prefix", std::string(prefix)},
                {"max-keys", absl::StrCat(max_keys)}};
  if (!token.empty()) call.query.emplace_back("continuation-token", std::string(token));
  std::string body;
  const std::string what = absl::StrCat("listing ", options_.bucket, "/", prefix);
  RETURN_IF_ERROR(Run(call, &body, what));
  if (body.find("<ListBucketResult") == std::string::npos) {
    return absl::InternalError(absl::StrCat(what, ": the answer is not a ListBucketResult"));
  }
  ListPage page;
  for (size_t at = body.find("<Contents>"); at != std::string::npos;
       at = body.find("<Contents>", at + 1)) {
    const size_t end = body.find("</Contents>", at);
    if (end == std::string::npos) {
      return absl::InternalError(absl::StrCat(what, ": truncated <Contents>"));
    }
    const std::string item = body.substr(at, end - at);
    ListedObject o;
    o.key = XmlUnescape(XmlField(item, "Key"));
    std::string error;
    if (o.key.empty() || !absl::SimpleAtoi(XmlField(item, "Size"), &o.size) ||
        !absl::ParseTime(absl::RFC3339_full, XmlField(item, "LastModified"), &o.last_modified,
                         &error)) {
      return absl::InternalError(absl::StrCat(what, ": cannot read the entry ", item));
    }
    page.objects.push_back(std::move(o));
  }
  if (XmlField(body, "IsTruncated") == "true") {
    page.next_token = XmlUnescape(XmlField(body, "NextContinuationToken"));
    if (page.next_token.empty()) {
      return absl::InternalError(absl::StrCat(what, ": truncated, but no continuation token"));
    }
  }
  return page;
}

absl::Status S3Client::Delete(absl::string_view key) {
  Call call{"DELETE", absl::StrCat("/", options_.bucket, "/", key)};
  std::string response;
  absl::Status s = Run(call, &response, absl::StrCat("deleting ", key));
  if (absl::IsNotFound(s)) return absl::OkStatus();
  return s;
}

absl::Status S3Client::CreateBucket() {
  // us-east-1 takes no body; other regions name themselves.
  const std::string config =
      options_.region == "us-east-1"
          ? ""
          : absl::StrCat("<CreateBucketConfiguration><LocationConstraint>", options_.region,
                         "</LocationConstraint></CreateBucketConfiguration>");
  Body body;
  body.data = config;
  body.size = static_cast<int64_t>(config.size());
  Call call{"PUT", absl::StrCat("/", options_.bucket), Sha256Hex(config), &body};
  std::string response;
  absl::Status s = Run(call, &response, absl::StrCat("creating bucket ", options_.bucket));
  if (!s.ok() && (absl::StrContains(s.message(), "BucketAlreadyOwnedByYou") ||
                  absl::StrContains(s.message(), "BucketAlreadyExists"))) {
    return absl::OkStatus();
  }
  return s;
}

}  // namespace avatar::s3
