// ObjectStore conformance cases for List (paging, prefixes, order), Delete and DeletePrefix.
#include <algorithm>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "common/objstore/object_store_conformance_internal.h"
#include "common/util/sha256.h"

namespace avatar {
namespace objstore_conformance {
namespace {

// Lists every page of `prefix` with `page_size`, failing on repeated or out-of-order keys.
void ListAll(ObjectStore& store, const std::string& prefix, int page_size,
             std::vector<std::string>* keys, int* pages) {
  keys->clear();
  *pages = 0;
  std::string token;
  do {
    auto page = store.List(prefix, page_size, token);
    ASSERT_TRUE(page.ok()) << page.status();
    ++*pages;
    ASSERT_LE(static_cast<int>(page->objects.size()), page_size);
    for (const ObjectInfo& info : page->objects) {
      if (!keys->empty()) {
        ASSERT_LT(keys->back(), info.key) << "keys repeated or out of order across pages";
      }
      keys->push_back(info.key);
    }
    if (!page->next_page_token.empty()) {
      ASSERT_FALSE(page->objects.empty()) << "a page with a token must not be empty";
    }
    token = page->next_page_token;
    ASSERT_LT(*pages, 10000) << "List paging does not terminate";
  } while (!token.empty());
}

std::vector<std::string> Keys(const ListResult& result) {
  std::vector<std::string> keys;
  for (const ObjectInfo& info : result.objects) keys.push_back(info.key);
  return keys;
}

void ListPagingWithPrefix(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  std::vector<std::string> expected;
  for (int i = 0; i < 25; ++i) {
    // Mixed depths so paging crosses directory boundaries.
    const std::string key = i % 3 == 0 ? absl::StrFormat("dir/sub%d/obj", i)
                                       : absl::StrFormat("dir/obj%02d", i);
    OS_ASSERT_OK(store.Put(key, key));
    expected.push_back(key);
  }
  OS_ASSERT_OK(store.Put("dir-sibling", "x"));
  OS_ASSERT_OK(store.Put("dis", "x"));
  OS_ASSERT_OK(store.Put("a-first", "x"));
  std::sort(expected.begin(), expected.end());
  std::vector<std::string> keys;
  int pages = 0;
  ListAll(store, "dir/", 7, &keys, &pages);
  EXPECT_EQ(keys, expected);
  EXPECT_EQ(pages, 4);  // 7 + 7 + 7 + 4
  ListAll(store, "dir/", 1, &keys, &pages);
  EXPECT_EQ(keys, expected);
  // Everything, in key order, across pages.
  ListAll(store, "", 4, &keys, &pages);
  std::vector<std::string> everything = expected;
  everything.insert(everything.end(), {"dir-sibling", "dis", "a-first"});
  std::sort(everything.begin(), everything.end());
  EXPECT_EQ(keys, everything);
}

void ListPageSizeEqualsCount(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  for (const char* key : {"p/1", "p/2", "p/3"}) OS_ASSERT_OK(store.Put(key, key));
  OS_ASSIGN_OR_FAIL(ListResult exact, store.List("p/", 3));
  EXPECT_EQ(Keys(exact), (std::vector<std::string>{"p/1", "p/2", "p/3"}));
  EXPECT_EQ(exact.next_page_token, "") << "no further page exists";
  OS_ASSIGN_OR_FAIL(ListResult first, store.List("p/", 2));
  EXPECT_EQ(Keys(first), (std::vector<std::string>{"p/1", "p/2"}));
  ASSERT_FALSE(first.next_page_token.empty());
  OS_ASSIGN_OR_FAIL(ListResult second, store.List("p/", 2, first.next_page_token));
  EXPECT_EQ(Keys(second), (std::vector<std::string>{"p/3"}));
  EXPECT_EQ(second.next_page_token, "");
}

void ListPrefixIsPlainStringPrefix(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  // '-' and '.' sort before '/', so directory-order walks get these wrong if done naively.
  const std::vector<std::string> all = {"a-b", "a.b/c", "a/b", "a/b-x", "a/bc/d", "a0",
                                        "ab", "b"};
  for (const std::string& key : all) OS_ASSERT_OK(store.Put(key, key));
  struct Expect {
    std::string prefix;
    std::vector<std::string> keys;
  };
  const Expect cases[] = {
      {"", all},
      {"a", {"a-b", "a.b/c", "a/b", "a/b-x", "a/bc/d", "a0", "ab"}},
      {"a/", {"a/b", "a/b-x", "a/bc/d"}},
      {"a/b", {"a/b", "a/b-x", "a/bc/d"}},
      {"a/b/", {}},
      {"a/bc", {"a/bc/d"}},
      {"a.", {"a.b/c"}},
      {"ab", {"ab"}},
      {"zzz", {}},
  };
  for (const Expect& c : cases) {
    OS_ASSIGN_OR_FAIL(ListResult result, store.List(c.prefix));
    EXPECT_EQ(Keys(result), c.keys) << "prefix \"" << c.prefix << "\"";
    EXPECT_EQ(result.next_page_token, "");
    std::vector<std::string> paged;
    int pages = 0;
    ListAll(store, c.prefix, 2, &paged, &pages);
    EXPECT_EQ(paged, c.keys) << "prefix \"" << c.prefix << "\" with page_size 2";
  }
}

void ListReportsObjectInfo(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSERT_OK(store.Put("info/x", "12345"));
  OS_ASSERT_OK(store.Put("info/y", ""));
  OS_ASSIGN_OR_FAIL(ListResult result, store.List("info/"));
  ASSERT_EQ(result.objects.size(), 2u);
  for (const ObjectInfo& listed : result.objects) {
    OS_ASSIGN_OR_FAIL(ObjectInfo stat, store.Stat(listed.key));
    EXPECT_EQ(listed.size, stat.size);
    EXPECT_EQ(listed.sha256, stat.sha256);
    EXPECT_EQ(listed.generation, stat.generation);
  }
  EXPECT_EQ(result.objects[0].size, 5);
  EXPECT_EQ(result.objects[0].sha256, Sha256Hex("12345"));
}

void ListInvalidArguments(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_EXPECT_ERROR(store.List("", 0), absl::StatusCode::kInvalidArgument, "page_size");
  OS_EXPECT_ERROR(store.List("", -3), absl::StatusCode::kInvalidArgument, "page_size");
  OS_EXPECT_ERROR(store.List("bad prefix"), absl::StatusCode::kInvalidArgument, "space");
  OS_EXPECT_ERROR(store.List(std::string("a\0", 2)), absl::StatusCode::kInvalidArgument,
                  "prefix");
  OS_ASSIGN_OR_FAIL(ListResult empty, store.List(""));
  EXPECT_TRUE(empty.objects.empty());
  EXPECT_EQ(empty.next_page_token, "");
}

void DeleteRemovesObject(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  OS_ASSERT_OK(store.Put("d/one/x", "x"));
  OS_ASSERT_OK(store.Put("d/two", "y"));
  OS_ASSERT_OK(store.Delete("d/one/x"));
  OS_EXPECT_ERROR(store.Stat("d/one/x"), absl::StatusCode::kNotFound, "d/one/x");
  OS_EXPECT_ERROR(store.Get("d/one/x"), absl::StatusCode::kNotFound, "d/one/x");
  OS_EXPECT_ERROR(store.Delete("d/one/x"), absl::StatusCode::kNotFound, "d/one/x");
  OS_ASSIGN_OR_FAIL(ListResult result, store.List("d"));
  EXPECT_EQ(Keys(result), std::vector<std::string>{"d/two"});
  // The emptied "directory" does not get in the way of a key with its name.
  OS_EXPECT_OK(store.Put("d/one", "now a leaf"));
  OS_ASSIGN_OR_FAIL(std::string data, store.Get("d/one"));
  EXPECT_EQ(data, "now a leaf");
}

void DeletePrefixRemovesOnlyThePrefix(ObjectStore& store, const ObjectStoreConformanceOptions&) {
  std::set<std::string> keep = {"del-keep", "dek", "delx/y", "a"};
  for (const std::string& key : keep) OS_ASSERT_OK(store.Put(key, "k"));
  for (int i = 0; i < 30; ++i) {
    OS_ASSERT_OK(store.Put(absl::StrFormat("del/%d/f%d", i % 4, i), "gone"));
  }
  OS_ASSIGN_OR_FAIL(int64_t deleted, store.DeletePrefix("del/"));
  EXPECT_EQ(deleted, 30);
  OS_ASSIGN_OR_FAIL(ListResult rest, store.List(""));
  const std::vector<std::string> rest_keys = Keys(rest);
  EXPECT_EQ(std::set<std::string>(rest_keys.begin(), rest_keys.end()), keep);
  OS_ASSIGN_OR_FAIL(int64_t none, store.DeletePrefix("nothing/"));
  EXPECT_EQ(none, 0);
  OS_ASSIGN_OR_FAIL(int64_t all, store.DeletePrefix(""));
  EXPECT_EQ(all, static_cast<int64_t>(keep.size()));
  OS_ASSIGN_OR_FAIL(ListResult empty, store.List(""));
  EXPECT_TRUE(empty.objects.empty());
}

}  // namespace

std::vector<Case> ListDeleteCases() {
  return {
      {"ListPagingWithPrefix", ListPagingWithPrefix},
      {"ListPageSizeEqualsCount", ListPageSizeEqualsCount},
      {"ListPrefixIsPlainStringPrefix", ListPrefixIsPlainStringPrefix},
      {"ListReportsObjectInfo", ListReportsObjectInfo},
      {"ListInvalidArguments", ListInvalidArguments},
      {"DeleteRemovesObject", DeleteRemovesObject},
      {"DeletePrefixRemovesOnlyThePrefix", DeletePrefixRemovesOnlyThePrefix},
  };
}

}  // namespace objstore_conformance
}  // namespace avatar
