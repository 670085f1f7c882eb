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
// A writer holds at most part_bytes in memory: an object that fits is one PUT at Commit; a
// larger one is a multipart upload whose parts go out while the writer is appended to, and
// is assembled at Commit (objects up to 10,000 parts: 156 GiB at the default 16 MiB). A
// writer dropped or failed before Commit aborts its upload. A blob can be orphaned
// (uploaded, then the catalog unreachable or the process gone before it was published);
// orphans are never visible, and SweepOrphanBlobs (periodically with
// orphan_sweep_interval_s) deletes the old ones. A process killed mid-upload leaves the
// upload's parts, which no listing shows: on AWS the bucket needs a lifecycle rule that
// aborts incomplete multipart uploads (MinIO purges them after 24 h by itself; README.md).
#ifndef AVATAR_COMMON_OBJSTORE_S3_OBJECT_STORE_H_
#define AVATAR_COMMON_OBJSTORE_S3_OBJECT_STORE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/objstore/object_store.h"
#include "common/s3/s3_client.h"
#include "common/util/cancel.h"

namespace avatar {

struct OrphanSweepOptions {
  // Blobs younger than this (by S3's LastModified) are left alone: a writer may have
  // uploaded one and not yet published it. Far longer than any upload should take: a
  // multipart upload's LastModified is when it started (on AWS), not when it was assembled.
  double min_age_s = 24 * 3600;
  // A guard against a store pointed at the wrong catalog (which would name none of the
  // bucket's blobs): refuse, deleting nothing, when more than guard_min_orphans old blobs
  // are unreferenced and they are more than max_orphan_fraction of the old blobs.
  double max_orphan_fraction = 0.5;
  int64_t guard_min_orphans = 100;
  int page_size = 1000;  // S3 listing page (1..1000)
  // A pass stops listing once it has this many orphans to delete (their keys are held in
  // memory); the next pass goes on. The guard then judges the blobs listed so far.
  int64_t max_deletes = 100000;
  const CancelToken* cancel = nullptr;

  absl::Status Validate() const;
};

struct OrphanSweepStats {
  int64_t blobs = 0;       // listed under the store's blob prefix
  int64_t referenced = 0;  // named by the catalog (current, or replaced and still retained)
  int64_t young = 0;       // unreferenced, younger than min_age_s: kept
  int64_t deleted = 0;
  int64_t deleted_bytes = 0;
  int64_t failed = 0;      // deletes that failed; the next sweep tries again
};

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
  // A writer buffers this much (the memory it holds); larger objects go as multipart
  // uploads in parts of this size. S3 takes 5 MiB (s3::kMinPartBytes) to 5 GiB per part and
  // 10,000 parts, so this also caps an object at 10,000 x part_bytes.
  int64_t part_bytes = int64_t{16} << 20;
  // Create the bucket at open (OK if it exists).
  bool create_bucket = false;
  // A background SweepOrphanBlobs every this many seconds (0: none), with
  // orphan_min_age_s; each result goes to on_orphan_sweep when set. One store per bucket
  // prefix should sweep (avatard: the coordinator's).
  double orphan_sweep_interval_s = 0;
  double orphan_min_age_s = 24 * 3600;
  std::function<void(const absl::StatusOr<OrphanSweepStats>&)> on_orphan_sweep;

  absl::Status Validate() const;
};

// Deletes the blobs under the store's blob prefix that its catalog does not name and that
// are older than min_age_s. One pass: S3's listing, in key order, merged with the catalog's
// blob names in the same order (one read-only cursor, held on one catalog connection for the
// listing: ~3,000 blobs/s against s3rver here); then the deletes. INVALID_ARGUMENT if
// `store` is not an S3 object store or for bad options, FAILED_PRECONDITION when the guard
// refuses, CANCELLED when options.cancel fires, UNAVAILABLE from S3 or PostgreSQL.
absl::StatusOr<OrphanSweepStats> SweepOrphanBlobs(ObjectStore& store,
                                                  const OrphanSweepOptions& options = {});

// Connects the catalog (UNAVAILABLE if PostgreSQL cannot be reached) and, with
// create_bucket, creates the bucket (UNAVAILABLE / PERMISSION_DENIED from S3).
absl::StatusOr<std::unique_ptr<ObjectStore>> OpenS3ObjectStore(
    const S3ObjectStoreOptions& options);

}  // namespace avatar

#endif  // AVATAR_COMMON_OBJSTORE_S3_OBJECT_STORE_H_
