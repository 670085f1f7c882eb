// ObjectStore on an S3-compatible bucket with a PostgreSQL catalog: what the services use past
// one machine, where every host reads and writes the same objects.
//
// S3 holds the bytes, each write as a new immutable blob (<blob_prefix>blobs/<random id>);
// the catalog (table <schema>.objects) maps each key to its current blob, size, sha256 and
// generation. A write uploads its blob, then publishes it in one catalog transaction that
// holds a per-key lock, so the interface's promises hold on any S3 server, with or without
// conditional PUTs:
// - if_generation_match is a compare-and-set in the catalog (exactly one of racing writers
//   wins); generations strictly increase per key (microsecond time, or +1);
// - nothing is visible before Commit, and a lost race deletes its blob again;
// - a reader keeps reading the blob it opened even after an overwrite or delete: replaced
//   blobs stay for retain_replaced_s, then a later write or delete removes them
//   (<schema>.object_garbage);
// - List, Stat and generations come from the catalog, so they are consistent at once.
// Objects are at most 5 GiB (one S3 PUT; no multipart uploads). A blob can be orphaned
// (uploaded, catalog unreachable, the outcome unknown); orphans are never visible and cost
// only their bytes.
#ifndef AVATAR_COMMON_OBJSTORE_S3_OBJECT_STORE_H_
#define AVATAR_COMMON_OBJSTORE_S3_OBJECT_STORE_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/objstore/object_store.h"
#include "common/s3/s3_client.h"

namespace avatar {

struct S3ObjectStoreOptions {
  s3::S3ClientOptions s3;
  // Prefix of this store's blobs in the bucket ("" or ending in '/'), so several
  // deployments can share one bucket.
  std::string blob_prefix;
  // The catalog: a libpq connection string or postgresql:// URI, and the schema of its
  // tables (created if missing; may be the job store's).
  std::string catalog_conninfo;
  std::string catalog_schema = "avatar";
  int catalog_pool_size = 4;
  // How long a replaced or deleted object's bytes stay readable by readers opened before.
  double retain_replaced_s = 600;
  // A writer keeps this much in memory, then spills to a file under scratch_dir (default:
  // the system temporary directory).
  int64_t writer_memory_bytes = int64_t{8} << 20;
  std::string scratch_dir;
  // Create the bucket at open (OK if it exists).
  bool create_bucket = false;

  absl::Status Validate() const;
};

// Connects the catalog (UNAVAILABLE if PostgreSQL cannot be reached) and, with
// create_bucket, creates the bucket (UNAVAILABLE / PERMISSION_DENIED from S3).
absl::StatusOr<std::unique_ptr<ObjectStore>> OpenS3ObjectStore(
    const S3ObjectStoreOptions& options);

}  // namespace avatar

#endif  // AVATAR_COMMON_OBJSTORE_S3_OBJECT_STORE_H_
