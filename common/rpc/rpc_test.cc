#include <gtest/gtest.h>

#include "common/rpc/auth.h"
#include "common/rpc/grpc_status.h"

namespace avatar {
namespace {

TEST(GrpcStatusTest, RoundTripsCodeAndMessage) {
  absl::Status s = absl::FailedPreconditionError("stage 'train' not available in this build");
  grpc::Status g = ToGrpcStatus(s);
  EXPECT_EQ(g.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(g.error_message(), "stage 'train' not available in this build");
  EXPECT_EQ(FromGrpcStatus(g), s);
  EXPECT_TRUE(ToGrpcStatus(absl::OkStatus()).ok());
  EXPECT_EQ(StatusCodeName(absl::StatusCode::kInvalidArgument), "INVALID_ARGUMENT");
}

TEST(TokenAuthenticatorTest, ParsesAndRejects) {
  auto auth = TokenAuthenticator::FromString(
      "# comment\n0123456789abcdef0001 alice\n\n0123456789abcdef0002 bob\n");
  ASSERT_TRUE(auth.ok()) << auth.status();
  EXPECT_TRUE(auth->enabled());

  auto bad = TokenAuthenticator::FromString("shorttoken alice\n");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("shorter than 16"), std::string::npos);

  auto bad_tenant = TokenAuthenticator::FromString("0123456789abcdef0001 ../etc\n");
  EXPECT_EQ(bad_tenant.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad_tenant.status().message().find("must match"), std::string::npos);

  auto empty = TokenAuthenticator::FromString("# nothing\n");
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);

  EXPECT_EQ(TokenAuthenticator::FromFile("/nonexistent/tokens").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(TokenAuthenticatorTest, DisabledMeansDefaultTenant) {
  TokenAuthenticator auth;
  grpc::ServerContext ctx;
  auto tenant = auth.Authenticate(ctx);
  ASSERT_TRUE(tenant.ok());
  EXPECT_EQ(*tenant, "default");
}

}  // namespace
}  // namespace avatar
