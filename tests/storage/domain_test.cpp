// Domain document versions: content-addressed documents, and the exact one a session
// started with (SessionRecord::domain_sha256), kept across restarts.
#include <gtest/gtest.h>

#include <string>

#include "d4gr/storage/sha256.hpp"
#include "d4gr/storage/store.hpp"
#include "backends.hpp"

namespace d4gr::storage {
namespace {

using test::Backend;
using test::TestDatabase;

const std::string v1 = R"({"name":"kitchen","goals":["tea"]})";
const std::string v2 = R"({"name":"kitchen","goals":["tea","coffee"]})";

SessionRecord make_session(const std::string& id, std::optional<std::string> sha) {
  SessionRecord s;
  s.id = id;
  s.user_id = "u1";
  s.domain = "kitchen";
  s.policy = "d4gr";
  s.created_at_ms = 100;
  s.domain_sha256 = std::move(sha);
  return s;
}

class DomainDocuments : public ::testing::TestWithParam<Backend> {
 protected:
  DomainDocuments() : db_(GetParam()) {}
  TestDatabase db_;
};
D4GR_ON_BOTH_BACKENDS(DomainDocuments);

TEST_P(DomainDocuments, StoredByContentAndIdempotent) {
  Store store = Store::open(db_.location());
  EXPECT_FALSE(store.get_domain_document(sha256_hex(v1)).has_value());
  ASSERT_TRUE(store.put_domain_document("kitchen", sha256_hex(v1), v1, 10).ok());
  ASSERT_TRUE(store.put_domain_document("kitchen", sha256_hex(v2), v2, 20).ok());
  EXPECT_EQ(store.get_domain_document(sha256_hex(v1)), v1);
  EXPECT_EQ(store.get_domain_document(sha256_hex(v2)), v2);
  // Storing the same text again (even under another name) is ok and changes nothing.
  EXPECT_TRUE(store.put_domain_document("kitchen", sha256_hex(v1), v1, 30).ok());
  EXPECT_TRUE(store.put_domain_document("other", sha256_hex(v1), v1, 40).ok());
  EXPECT_EQ(store.get_domain_document(sha256_hex(v1)), v1);
}

TEST_P(DomainDocuments, TheAddressMustBeTheContentsSha256) {
  Store store = Store::open(db_.location());
  const Status wrong = store.put_domain_document("kitchen", sha256_hex(v2), v1, 10);
  EXPECT_EQ(wrong.code(), errc::invalid_argument) << wrong;
  EXPECT_FALSE(store.get_domain_document(sha256_hex(v2)).has_value());
  EXPECT_EQ(store.put_domain_document("kitchen", "ABC", v1, 10).code(), errc::invalid_argument);
  std::string upper = sha256_hex(v1);
  for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  EXPECT_EQ(store.put_domain_document("kitchen", upper, v1, 10).code(), errc::invalid_argument);
  EXPECT_EQ(store.put_domain_document("", sha256_hex(v1), v1, 10).code(), errc::invalid_argument);
}

TEST_P(DomainDocuments, ASessionKeepsTheExactDocumentItStartedWithAcrossRestarts) {
  const std::string path = db_.location();
  {
    Store store = Store::open(path);
    ASSERT_TRUE(store.put_domain_document("kitchen", sha256_hex(v1), v1, 10).ok());
    ASSERT_TRUE(store.create_session(make_session("old", sha256_hex(v1))).ok());
    // The domain is replaced; a new session starts on the new text.
    ASSERT_TRUE(store.put_domain_document("kitchen", sha256_hex(v2), v2, 20).ok());
    ASSERT_TRUE(store.create_session(make_session("new", sha256_hex(v2))).ok());
    ASSERT_TRUE(store.create_session(make_session("none", std::nullopt)).ok());
  }
  Store store = Store::open(path);
  const auto old_session = store.get_session("old");
  ASSERT_TRUE(old_session.has_value());
  EXPECT_EQ(old_session->domain_sha256, sha256_hex(v1));
  EXPECT_EQ(store.get_domain_document(*old_session->domain_sha256), v1);
  EXPECT_EQ(store.get_session("new")->domain_sha256, sha256_hex(v2));
  EXPECT_EQ(store.get_session("none")->domain_sha256, std::nullopt);
  // Every read of sessions carries it.
  for (const SessionRecord& s : store.open_sessions()) {
    EXPECT_EQ(s, *store.get_session(s.id));
  }
  const auto listed = store.list_sessions({});
  ASSERT_EQ(listed.size(), 3U);
  for (const SessionRecord& s : listed) EXPECT_EQ(s, *store.get_session(s.id));
  EXPECT_EQ(listed[0].domain_sha256.has_value() + listed[1].domain_sha256.has_value() +
                listed[2].domain_sha256.has_value(),
            2);
}

TEST_P(DomainDocuments, ASessionCannotNameAMissingOrMalformedDocument) {
  Store store = Store::open(db_.location());
  const Status missing = store.create_session(make_session("s1", sha256_hex(v1)));
  EXPECT_EQ(missing.code(), errc::not_found) << missing;
  EXPECT_NE(missing.message().find("put_domain_document"), std::string::npos) << missing;
  EXPECT_FALSE(store.get_session("s1").has_value());
  EXPECT_EQ(store.create_session(make_session("s1", "not-a-sha")).code(), errc::invalid_argument);
  EXPECT_FALSE(store.get_session("s1").has_value());
}

}  // namespace
}  // namespace d4gr::storage
