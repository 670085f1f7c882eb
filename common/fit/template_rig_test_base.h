// A gtest fixture base for tests of the template head and its ARKit rig: both built once per
// test binary (fit::testing::SharedTemplateRig) and exposed as mesh_ / rig_. Test-only (it
// needs gtest; benchmarks use SharedTemplateRig directly).
#ifndef AVATAR_COMMON_FIT_TEMPLATE_RIG_TEST_BASE_H_
#define AVATAR_COMMON_FIT_TEMPLATE_RIG_TEST_BASE_H_

#include <gtest/gtest.h>

#include "common/fit/synthetic_scene.h"

namespace avatar::fit::testing {

class TemplateRigTest : public ::testing::Test {
 protected:
  // A fixture with more to set up calls this first and returns on HasFatalFailure().
  static void SetUpTestSuite() {
    const auto& shared = SharedTemplateRig();
    ASSERT_TRUE(shared.ok()) << shared.status();
    mesh_ = &shared->mesh;
    rig_ = &shared->rig;
  }
  static inline const head::HeadMesh* mesh_ = nullptr;
  static inline const rig::Rig* rig_ = nullptr;
};

}  // namespace avatar::fit::testing

#endif  // AVATAR_COMMON_FIT_TEMPLATE_RIG_TEST_BASE_H_
