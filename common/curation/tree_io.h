// Versioned binary format of the hierarchical tree, to bytes and to the ObjectStore.
// Loading another format version fails with FAILED_PRECONDITION (rebuild the tree).
#ifndef AVATAR_COMMON_CURATION_TREE_IO_H_
#define AVATAR_COMMON_CURATION_TREE_IO_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/curation/hierarchical_tree.h"
#include "common/objstore/object_store.h"

namespace avatar::curation {

// Layout (little-endian): "AVKDTREE" magic, uint32 format version, then levels (names,
// dims, cluster counts), ids, per-level feature matrices (float32, column-major) and the
// nodes (depth, centre, children, items).
inline constexpr uint32_t kTreeFormatVersion = 1;

std::string SerializeTree(const HierarchicalTree& tree);
// INVALID_ARGUMENT: not a tree or corrupt/truncated; FAILED_PRECONDITION: another version.
absl::StatusOr<HierarchicalTree> DeserializeTree(absl::string_view bytes);

// Through ObjectStore's streaming writer/reader (so no whole second copy is needed).
absl::StatusOr<ObjectInfo> SaveTree(ObjectStore& store, absl::string_view key, const HierarchicalTree& tree,
                                    const WriteOptions& options = {});
absl::StatusOr<HierarchicalTree> LoadTree(ObjectStore& store, absl::string_view key);

}  // namespace avatar::curation

#endif  // AVATAR_COMMON_CURATION_TREE_IO_H_
