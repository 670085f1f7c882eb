// Filesystem ObjectStore: durable, crash-consistent objects as plain files under one root,
// for single-node deployments and tests. One process (one store instance) owns a root.
//
// On-disk layout under FsObjectStoreOptions::root:
//   LOCK            flock()ed while a store instance has the root open (a second open fails
//                   with FAILED_PRECONDITION instead of racing on the per-key locks).
//   objects/<key>   the object's bytes, a plain file ('/' in keys become directories), so
//                   `cat root/objects/datasets/x/frames.bin` shows the object.
//   meta/<key>      text sidecar describing objects/<key>, one "name value" per line:
//                     avatar-object-meta v1
//                     size <bytes>
//                     sha256 <64 lowercase hex>
//                     generation <int64, > 0>
//                     updated_us <unix microseconds>
//                     inode <inode number of the objects/<key> file it describes>
//   tmp/            writers stream here (<id>.data, <id>.meta); emptied when a store opens.
//
// Commit (under the key's mutex; conditional writes are checked under it): fsync the data
// temp file, write + fsync the meta temp file (recording the data file's inode), rename data
// into objects/, rename meta into meta/, fsync both parent directories. Generation is
// max(now in µs, previous + 1). A crash between the two renames leaves a meta whose inode
// differs from the data file (or no meta); Stat/NewReader/List notice and repair it:
// recompute sha256 and size, bump the generation, rewrite meta. A data file is the source of
// existence: Delete removes meta first, then data, then prunes empty parent directories.
// Readers open the data file first and then check its inode against meta, so they always
// read one complete generation even while it is being replaced.
//
// Limitation of plain-file layout: a key cannot also be a directory of other keys ("a" and
// "a/b" cannot both exist); such a write fails with FAILED_PRECONDITION.
#ifndef AVATAR_COMMON_OBJSTORE_FS_OBJECT_STORE_H_
#define AVATAR_COMMON_OBJSTORE_FS_OBJECT_STORE_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/objstore/object_store.h"

namespace avatar {

struct FsObjectStoreOptions {
  // Root directory; created with its parents if missing. Required.
  std::string root;
  // fsync data, metadata and directories on every commit and delete (default true). false
  // keeps readers crash-consistent (renames stay atomic) but may lose the latest writes on
  // power loss; meant for scratch stores and tests on slow disks.
  bool fsync = true;

  absl::Status Validate() const;
};

// FAILED_PRECONDITION if another store instance holds the root's LOCK.
absl::StatusOr<std::unique_ptr<ObjectStore>> NewFsObjectStore(
    const FsObjectStoreOptions& options);

}  // namespace avatar

#endif  // AVATAR_COMMON_OBJSTORE_FS_OBJECT_STORE_H_
