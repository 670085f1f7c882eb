// Binary tree format (see tree_io.h).
#include "common/curation/tree_io.h"

#include <cstring>

#include "absl/strings/str_cat.h"

namespace avatar::curation {
namespace {

constexpr char kMagic[8] = {'A', 'V', 'K', 'D', 'T', 'R', 'E', 'E'};

// x86/ARM hosts are little-endian; the format is defined little-endian.
class Writer {
 public:
  void U32(uint32_t v) { Raw(&v, 4); }
  void I32(int32_t v) { Raw(&v, 4); }
  void Str(const std::string& s) {
    U32(static_cast<uint32_t>(s.size()));
    out_.append(s);
  }
  void Floats(const float* p, size_t n) { Raw(p, 4 * n); }
  void Raw(const void* p, size_t n) { out_.append(static_cast<const char*>(p), n); }
  std::string Take() { return std::move(out_); }

 private:
  std::string out_;
};

class Reader {
 public:
  explicit Reader(absl::string_view in) : in_(in) {}
  bool Raw(void* p, size_t n) {
    if (in_.size() - pos_ < n) return false;
    std::memcpy(p, in_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  bool U32(uint32_t* v) { return Raw(v, 4); }
  bool I32(int32_t* v) { return Raw(v, 4); }
  bool Str(std::string* s) {
    uint32_t n;
    if (!U32(&n) || in_.size() - pos_ < n) return false;
    s->assign(in_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  // Guards sizes read from the file before allocating.
  bool Fits(uint64_t count, uint64_t bytes_each) const {
    return bytes_each == 0 || count <= (in_.size() - pos_) / bytes_each;
  }
  bool Floats(float* p, size_t n) { return Raw(p, 4 * n); }
  bool AtEnd() const { return pos_ == in_.size(); }

 private:
  absl::string_view in_;
  size_t pos_ = 0;
};

absl::Status Truncated(const char* what) {
  return absl::InvalidArgumentError(absl::StrCat("k-d tree data is truncated or corrupt (", what, ")"));
}

}  // namespace

std::string SerializeTree(const HierarchicalTree& tree) {
  Writer w;
  w.Raw(kMagic, sizeof(kMagic));
  w.U32(kTreeFormatVersion);
  const int L = tree.num_levels();
  w.U32(L);
  for (int l = 0; l < L; ++l) {
    w.Str(tree.level_names()[l]);
    w.U32(static_cast<uint32_t>(tree.level_features(l).rows()));
  }
  for (int k : tree.clusters_per_level()) w.I32(k);
  w.U32(tree.num_items());
  for (const std::string& id : tree.ids()) w.Str(id);
  for (int l = 0; l < L; ++l) w.Floats(tree.level_features(l).data(), tree.level_features(l).size());
  w.U32(static_cast<uint32_t>(tree.nodes().size()));
  for (const HierarchicalTree::Node& n : tree.nodes()) {
    w.I32(n.depth);
    w.U32(static_cast<uint32_t>(n.centre.size()));
    w.Floats(n.centre.data(), n.centre.size());
    w.U32(static_cast<uint32_t>(n.children.size()));
    for (int c : n.children) w.I32(c);
    w.U32(static_cast<uint32_t>(n.items.size()));
    for (int i : n.items) w.I32(i);
  }
  return w.Take();
}

absl::StatusOr<HierarchicalTree> DeserializeTree(absl::string_view bytes) {
  Reader r(bytes);
  char magic[8];
  if (!r.Raw(magic, 8) || std::memcmp(magic, kMagic, 8) != 0) {
    return absl::InvalidArgumentError("not a k-d tree file (missing AVKDTREE header)");
  }
  uint32_t version;
  if (!r.U32(&version)) return Truncated("version");
  if (version != kTreeFormatVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "k-d tree format version ", version, " is not readable by this build (it reads version ",
        kTreeFormatVersion, "); rebuild the tree from the analysed frames"));
  }
  uint32_t L;
  if (!r.U32(&L) || L == 0 || L > 64) return Truncated("level count");
  std::vector<std::string> names(L);
  std::vector<uint32_t> dims(L);
  for (uint32_t l = 0; l < L; ++l) {
    if (!r.Str(&names[l]) || !r.U32(&dims[l])) return Truncated("levels");
  }
  std::vector<int> ks(L - 1);
  for (auto& k : ks) {
    int32_t v;
    if (!r.I32(&v)) return Truncated("cluster counts");
    k = v;
  }
  uint32_t n;
  if (!r.U32(&n) || !r.Fits(n, 4)) return Truncated("image count");
  std::vector<std::string> ids(n);
  for (auto& id : ids) {
    if (!r.Str(&id)) return Truncated("ids");
  }
  std::vector<Eigen::MatrixXf> levels(L);
  for (uint32_t l = 0; l < L; ++l) {
    if (!r.Fits(static_cast<uint64_t>(dims[l]) * n, 4)) return Truncated("features");
    levels[l].resize(dims[l], n);
    if (!r.Floats(levels[l].data(), levels[l].size())) return Truncated("features");
  }
  uint32_t num_nodes;
  if (!r.U32(&num_nodes) || !r.Fits(num_nodes, 16)) return Truncated("node count");
  std::vector<HierarchicalTree::Node> nodes(num_nodes);
  for (auto& nd : nodes) {
    uint32_t cdim, nc, ni;
    if (!r.I32(&nd.depth) || !r.U32(&cdim) || !r.Fits(cdim, 4)) return Truncated("node");
    nd.centre.resize(cdim);
    if (!r.Floats(nd.centre.data(), cdim) || !r.U32(&nc) || !r.Fits(nc, 4)) return Truncated("node");
    nd.children.resize(nc);
    for (auto& c : nd.children) {
      if (!r.I32(&c)) return Truncated("children");
    }
    if (!r.U32(&ni) || !r.Fits(ni, 4)) return Truncated("node items");
    nd.items.resize(ni);
    for (auto& i : nd.items) {
      if (!r.I32(&i)) return Truncated("items");
    }
  }
  if (!r.AtEnd()) return Truncated("trailing bytes");
  return HierarchicalTree::FromParts(std::move(names), std::move(ks), std::move(ids), std::move(levels),
                                     std::move(nodes));
}

absl::StatusOr<ObjectInfo> SaveTree(ObjectStore& store, absl::string_view key, const HierarchicalTree& tree,
                                    const WriteOptions& options) {
  absl::StatusOr<std::unique_ptr<ObjectWriter>> writer = store.NewWriter(key, options);
  if (!writer.ok()) return writer.status();
  if (absl::Status s = (*writer)->Append(SerializeTree(tree)); !s.ok()) return s;
  return (*writer)->Commit();
}

absl::StatusOr<HierarchicalTree> LoadTree(ObjectStore& store, absl::string_view key) {
  absl::StatusOr<std::unique_ptr<ObjectReader>> reader = store.NewReader(key);
  if (!reader.ok()) return reader.status();
  std::string bytes, chunk;
  for (;;) {
    if (absl::Status s = (*reader)->Read(1 << 20, &chunk); !s.ok()) return s;
    if (chunk.empty()) break;
    bytes += chunk;
  }
  absl::StatusOr<HierarchicalTree> tree = DeserializeTree(bytes);
  if (!tree.ok()) {
    return absl::Status(tree.status().code(), absl::StrCat("loading '", key, "': ", tree.status().message()));
  }
  return tree;
}

}  // namespace avatar::curation
