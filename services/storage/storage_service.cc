#include "services/storage/storage_service.h"

#include "absl/strings/str_cat.h"
#include "common/rpc/auth.h"
#include "common/rpc/grpc_status.h"
#include "common/util/status_macros.h"

namespace avatar {
namespace {

void ToProto(const ObjectInfo& in, v1::StoredObjectInfo* out) {
  out->set_key(in.key);
  out->set_size(in.size);
  out->set_sha256(in.sha256);
  out->set_generation(in.generation);
  out->set_updated_us(absl::ToUnixMicros(in.updated));
}

ObjectInfo FromProto(const v1::StoredObjectInfo& in) {
  ObjectInfo out;
  out.key = in.key();
  out.size = in.size();
  out.sha256 = in.sha256();
  out.generation = in.generation();
  out.updated = absl::FromUnixMicros(in.updated_us());
  return out;
}

constexpr size_t kChunk = 1 << 20;

}  // namespace

grpc::Status StorageServiceImpl::Put(grpc::ServerContext* ctx,
                                     grpc::ServerReader<v1::PutObjectRequest>* reader,
                                     v1::StoredObjectInfo* resp) {
  if (auto st = CheckInternalToken(*ctx, token_); !st.ok()) return st;
  v1::PutObjectRequest msg;
  if (!reader->Read(&msg)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "empty Put stream");
  }
  WriteOptions wo;
  if (msg.has_if_generation_match()) wo.if_generation_match = msg.if_generation_match();
  auto writer = store_->NewWriter(msg.key(), wo);
  if (!writer.ok()) return ToGrpcStatus(writer.status());
  while (true) {
    if (!msg.data().empty()) {
      absl::Status st = (*writer)->Append(msg.data());
      if (!st.ok()) return ToGrpcStatus(st);
    }
    if (msg.commit()) break;
    if (!reader->Read(&msg)) {
      // No commit: the writer is dropped and nothing becomes visible.
      return grpc::Status(grpc::StatusCode::ABORTED, "Put stream ended without commit");
    }
  }
  auto info = (*writer)->Commit();
  if (!info.ok()) return ToGrpcStatus(info.status());
  ToProto(*info, resp);
  return grpc::Status::OK;
}

grpc::Status StorageServiceImpl::Get(grpc::ServerContext* ctx, const v1::GetObjectRequest* req,
                                     grpc::ServerWriter<v1::GetObjectResponse>* writer) {
  if (auto st = CheckInternalToken(*ctx, token_); !st.ok()) return st;
  auto reader = store_->NewReader(req->key(), ByteRange{req->offset(), req->length()});
  if (!reader.ok()) return ToGrpcStatus(reader.status());
  v1::GetObjectResponse msg;
  ToProto((*reader)->info(), msg.mutable_info());
  std::string buf;
  while (true) {
    absl::Status st = (*reader)->Read(kChunk, &buf);
    if (!st.ok()) return ToGrpcStatus(st);
    if (buf.empty() && !msg.has_info()) break;
    msg.set_data(buf);
    if (!writer->Write(msg)) return grpc::Status::OK;
    if (buf.empty()) break;
    msg.Clear();
  }
  return grpc::Status::OK;
}

grpc::Status StorageServiceImpl::Stat(grpc::ServerContext* ctx, const v1::StatObjectRequest* req,
                                      v1::StoredObjectInfo* resp) {
  if (auto st = CheckInternalToken(*ctx, token_); !st.ok()) return st;
  auto info = store_->Stat(req->key());
  if (!info.ok()) return ToGrpcStatus(info.status());
  ToProto(*info, resp);
  return grpc::Status::OK;
}

grpc::Status StorageServiceImpl::List(grpc::ServerContext* ctx, const v1::ListObjectsRequest* req,
                                      v1::ListObjectsResponse* resp) {
  if (auto st = CheckInternalToken(*ctx, token_); !st.ok()) return st;
  auto page = store_->List(req->prefix(), req->page_size(), req->page_token());
  if (!page.ok()) return ToGrpcStatus(page.status());
  for (const auto& o : page->objects) ToProto(o, resp->add_objects());
  resp->set_next_page_token(page->next_page_token);
  return grpc::Status::OK;
}

grpc::Status StorageServiceImpl::Delete(grpc::ServerContext* ctx,
                                        const v1::DeleteObjectRequest* req,
                                        v1::DeleteObjectResponse*) {
  if (auto st = CheckInternalToken(*ctx, token_); !st.ok()) return st;
  WriteOptions wo;
  if (req->has_if_generation_match()) wo.if_generation_match = req->if_generation_match();
  return ToGrpcStatus(store_->Delete(req->key(), wo));
}

namespace {

class RemoteStore;

void AddToken(grpc::ClientContext* ctx, const std::string& token) {
  if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
}

class RemoteWriter : public ObjectWriter {
 public:
  RemoteWriter(v1::StorageService::Stub* stub, const std::string& token, std::string key,
               const WriteOptions& options)
      : key_(std::move(key)) {
    AddToken(&ctx_, token);
    stream_ = stub->Put(&ctx_, &info_);
    first_.set_key(key_);
    if (options.if_generation_match) {
      first_.set_has_if_generation_match(true);
      first_.set_if_generation_match(*options.if_generation_match);
    }
  }
  ~RemoteWriter() override {
    if (!finished_) ctx_.TryCancel();  // uncommitted: the server stores nothing
    if (!finished_) stream_->Finish().ok();
  }
  absl::Status Append(absl::string_view data) override {
    if (finished_) return absl::FailedPreconditionError("writer already committed");
    size_ += data.size();
    // Key goes with the first message, data in chunks of at most 1 MiB.
    while (!data.empty() || !sent_first_) {
      v1::PutObjectRequest msg = sent_first_ ? v1::PutObjectRequest() : first_;
      size_t n = std::min(data.size(), kChunk);
      msg.set_data(std::string(data.substr(0, n)));
      data.remove_prefix(n);
      sent_first_ = true;
      if (!stream_->Write(msg)) return Broken();
      if (data.empty()) break;
    }
    return absl::OkStatus();
  }
  int64_t size() const override { return size_; }
  absl::StatusOr<ObjectInfo> Commit() override {
    if (finished_) return absl::FailedPreconditionError("writer already committed");
    v1::PutObjectRequest msg = sent_first_ ? v1::PutObjectRequest() : first_;
    msg.set_commit(true);
    finished_ = true;
    stream_->Write(msg);
    stream_->WritesDone();
    grpc::Status st = stream_->Finish();
    if (!st.ok()) return FromGrpcStatus(st);
    return FromProto(info_);
  }

 private:
  absl::Status Broken() {
    finished_ = true;
    return FromGrpcStatus(stream_->Finish());
  }
  std::string key_;
  grpc::ClientContext ctx_;
  v1::StoredObjectInfo info_;
  std::unique_ptr<grpc::ClientWriter<v1::PutObjectRequest>> stream_;
  v1::PutObjectRequest first_;
  bool sent_first_ = false;
  bool finished_ = false;
  int64_t size_ = 0;
};

class RemoteReader : public ObjectReader {
 public:
  static absl::StatusOr<std::unique_ptr<ObjectReader>> Open(v1::StorageService::Stub* stub,
                                                            const std::string& token,
                                                            const v1::GetObjectRequest& req) {
    auto r = std::unique_ptr<RemoteReader>(new RemoteReader);
    AddToken(&r->ctx_, token);
    r->stream_ = stub->Get(&r->ctx_, req);
    v1::GetObjectResponse first;
    if (!r->stream_->Read(&first)) {
      r->done_ = true;
      return FromGrpcStatus(r->stream_->Finish());
    }
    r->info_ = FromProto(first.info());
    r->pending_ = first.data();
    return std::unique_ptr<ObjectReader>(std::move(r));
  }
  ~RemoteReader() override {
    if (!done_) {
      ctx_.TryCancel();
      stream_->Finish().ok();
    }
  }
  absl::Status Read(size_t max_bytes, std::string* out) override {
    out->clear();
    while (pending_.empty() && !done_) {
      v1::GetObjectResponse msg;
      if (!stream_->Read(&msg)) {
        done_ = true;
        grpc::Status st = stream_->Finish();
        if (!st.ok()) return FromGrpcStatus(st);
        break;
      }
      pending_ = std::move(*msg.mutable_data());
      if (pending_.empty()) {
        // Server's end-of-object marker.
        continue;
      }
    }
    size_t n = std::min(max_bytes, pending_.size());
    out->assign(pending_, 0, n);
    pending_.erase(0, n);
    return absl::OkStatus();
  }
  const ObjectInfo& info() const override { return info_; }

 private:
  RemoteReader() = default;
  grpc::ClientContext ctx_;
  std::unique_ptr<grpc::ClientReader<v1::GetObjectResponse>> stream_;
  ObjectInfo info_;
  std::string pending_;
  bool done_ = false;
};

class RemoteStore : public ObjectStore {
 public:
  RemoteStore(std::shared_ptr<grpc::Channel> channel, std::string token)
      : stub_(v1::StorageService::NewStub(channel)), token_(std::move(token)) {}

  absl::StatusOr<std::unique_ptr<ObjectWriter>> NewWriter(absl::string_view key,
                                                          const WriteOptions& options) override {
    RETURN_IF_ERROR(ValidateKey(key));
    return std::unique_ptr<ObjectWriter>(
        new RemoteWriter(stub_.get(), token_, std::string(key), options));
  }
  absl::StatusOr<std::unique_ptr<ObjectReader>> NewReader(absl::string_view key,
                                                          ByteRange range) override {
    v1::GetObjectRequest req;
    req.set_key(std::string(key));
    req.set_offset(range.offset);
    req.set_length(range.length);
    return RemoteReader::Open(stub_.get(), token_, req);
  }
  absl::StatusOr<ObjectInfo> Stat(absl::string_view key) override {
    grpc::ClientContext ctx;
    AddToken(&ctx, token_);
    v1::StatObjectRequest req;
    req.set_key(std::string(key));
    v1::StoredObjectInfo info;
    grpc::Status st = stub_->Stat(&ctx, req, &info);
    if (!st.ok()) return FromGrpcStatus(st);
    return FromProto(info);
  }
  absl::StatusOr<ListResult> List(absl::string_view prefix, int page_size,
                                  absl::string_view page_token) override {
    grpc::ClientContext ctx;
    AddToken(&ctx, token_);
    v1::ListObjectsRequest req;
    req.set_prefix(std::string(prefix));
    req.set_page_size(page_size);
    req.set_page_token(std::string(page_token));
    v1::ListObjectsResponse resp;
    grpc::Status st = stub_->List(&ctx, req, &resp);
    if (!st.ok()) return FromGrpcStatus(st);
    ListResult out;
    for (const auto& o : resp.objects()) out.objects.push_back(FromProto(o));
    out.next_page_token = resp.next_page_token();
    return out;
  }
  absl::Status Delete(absl::string_view key, const WriteOptions& options) override {
    grpc::ClientContext ctx;
    AddToken(&ctx, token_);
    v1::DeleteObjectRequest req;
    req.set_key(std::string(key));
    if (options.if_generation_match) {
      req.set_has_if_generation_match(true);
      req.set_if_generation_match(*options.if_generation_match);
    }
    v1::DeleteObjectResponse resp;
    return FromGrpcStatus(stub_->Delete(&ctx, req, &resp));
  }

 private:
  std::unique_ptr<v1::StorageService::Stub> stub_;
  std::string token_;
};

}  // namespace

std::unique_ptr<ObjectStore> NewRemoteObjectStore(std::shared_ptr<grpc::Channel> channel,
                                                  std::string token) {
  return std::make_unique<RemoteStore>(std::move(channel), std::move(token));
}

}  // namespace avatar
