// Tests of the software renderer on synthetic meshes with analytic ground truth, plus
// golden images (regenerate with AVATAR_UPDATE_GOLDENS=1 and review them by eye).
#include "common/render/renderer.h"

#include <cmath>
#include <cstdlib>
#include <set>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "common/render/image_io.h"
#include "common/render/primitives.h"

namespace avatar::render {
namespace {

using ::testing::HasSubstr;

constexpr double kMaxAreaErrorFraction = 0.005;  // coverage vs analytic area, 4x4 AA
constexpr double kMaxDepthError = 1e-4;          // mesh units
constexpr double kMaxUvError = 2e-4;
constexpr double kMaxLandmarkSurfaceErrorPx = 1.0;  // rendered point vs vertex, pixels
constexpr double kGoldenMaxMeanAbsError = 1.0 / 255;
constexpr double kGoldenMaxPixelError = 8.0 / 255;   // allowed on at most 0.5% of pixels
constexpr double kGoldenMaxOutlierFraction = 0.005;

// Camera on the +z axis at distance `dist` looking at the origin, world y up.
Camera FrontCamera(int size, double dist, double fov_deg = 40) {
  return Camera::FromFov(size, size, fov_deg,
                         LookAt({0, 0, dist}, {0, 0, 0}, {0, 1, 0}));
}

// World point on the z = 0 plane seen at pixel (u, v) by FrontCamera.
Eigen::Vector3d FrontPlanePoint(const Camera& cam, double dist, double u, double v) {
  return {(u - cam.cx) * dist / cam.fx, -(v - cam.cy) * dist / cam.fy, 0};
}

RenderMesh Merge(const RenderMesh& a, const RenderMesh& b) {
  RenderMesh m;
  const int na = a.num_vertices();
  m.positions.resize(3, na + b.num_vertices());
  m.positions << a.positions, b.positions;
  m.uvs.resize(2, na + b.num_vertices());
  m.uvs << a.uvs, b.uvs;
  m.triangles.resize(3, a.num_triangles() + b.num_triangles());
  m.triangles << a.triangles, (b.triangles.array() + na).matrix();
  m.triangle_region = a.triangle_region;
  m.triangle_region.insert(m.triangle_region.end(), b.triangle_region.begin(),
                           b.triangle_region.end());
  return m;
}

Texture Checker(int size, int squares) {
  Texture t;
  t.width = t.height = size;
  t.rgb.resize(size * size * 3);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const bool odd = ((x * squares / size) + (y * squares / size)) % 2;
      float* p = &t.rgb[(y * size + x) * 3];
      p[0] = odd ? 0.9f : 0.2f;
      p[1] = odd ? 0.3f + 0.6f * x / size : 0.2f;
      p[2] = odd ? 0.2f : 0.3f + 0.6f * y / size;
    }
  }
  return t;
}

const std::vector<Eigen::Vector3f>& RegionColors() {
  static const auto* colors = new std::vector<Eigen::Vector3f>{
      {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 0}, {1, 0, 1}, {0, 1, 1}};
  return *colors;
}

double Sum(const ImageF& img) {
  double s = 0;
  for (float v : img.data) s += v;
  return s;
}

TEST(RenderTest, CoverageOfKnownTriangleMatchesArea) {
  const double dist = 2;
  const Camera cam = FrontCamera(128, dist);
  const double px[3][2] = {{10.3, 12.7}, {40.5, 110.9}, {100.2, 20.1}};
  RenderMesh mesh;
  mesh.positions.resize(3, 3);
  for (int k = 0; k < 3; ++k) {
    mesh.positions.col(k) = FrontPlanePoint(cam, dist, px[k][0], px[k][1]).cast<float>();
  }
  mesh.triangles.resize(3, 1);
  mesh.triangles << 0, 1, 2;
  const double area = 0.5 * std::abs((px[1][0] - px[0][0]) * (px[2][1] - px[0][1]) -
                                     (px[1][1] - px[0][1]) * (px[2][0] - px[0][0]));
  RenderOptions opt;
  opt.supersampling = 4;
  opt.cull_back_faces = false;
  auto out = Render(mesh, cam, nullptr, nullptr, opt);
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_NEAR(Sum(out->coverage), area, kMaxAreaErrorFraction * area);
  // The triangle's facing decides culling: seen from the camera it is front-facing.
  opt.cull_back_faces = true;
  auto culled = Render(mesh, cam, nullptr, nullptr, opt);
  ASSERT_TRUE(culled.ok());
  mesh.triangles << 0, 2, 1;
  auto flipped = Render(mesh, cam, nullptr, nullptr, opt);
  ASSERT_TRUE(flipped.ok());
  EXPECT_NEAR(Sum(culled->coverage) + Sum(flipped->coverage), area,
              kMaxAreaErrorFraction * area);
  EXPECT_TRUE(Sum(culled->coverage) == 0 || Sum(flipped->coverage) == 0);
}

TEST(RenderTest, SharedEdgesAreCoveredExactlyOnce) {
  // A fan of thin triangles around an off-grid centre: with the top-left rule every sample
  // is owned by exactly one triangle, so per-triangle coverages add up to the fan's.
  const double dist = 2;
  const Camera cam = FrontCamera(64, dist);
  constexpr int kFan = 17;
  RenderMesh fan;
  fan.positions.resize(3, kFan + 1);
  fan.positions.col(0) = FrontPlanePoint(cam, dist, 31.37, 30.81).cast<float>();
  for (int k = 0; k < kFan; ++k) {
    const double a = 2 * M_PI * k / kFan;
    fan.positions.col(k + 1) =
        FrontPlanePoint(cam, dist, 31.37 + 25 * std::cos(a), 30.81 - 25 * std::sin(a))
            .cast<float>();
  }
  fan.triangles.resize(3, kFan);
  for (int k = 0; k < kFan; ++k) fan.triangles.col(k) << 0, k + 1, (k + 1) % kFan + 1;
  RenderOptions opt;
  opt.supersampling = 1;
  opt.cull_back_faces = false;
  auto whole = Render(fan, cam, nullptr, nullptr, opt);
  ASSERT_TRUE(whole.ok()) << whole.status();
  ImageF summed(64, 64, 1, 0.f);
  for (int k = 0; k < kFan; ++k) {
    RenderMesh one = fan;
    one.triangles = fan.triangles.col(k);
    auto r = Render(one, cam, nullptr, nullptr, opt);
    ASSERT_TRUE(r.ok());
    for (size_t i = 0; i < summed.data.size(); ++i) summed.data[i] += r->coverage.data[i];
  }
  for (size_t i = 0; i < summed.data.size(); ++i) {
    ASSERT_EQ(summed.data[i], whole->coverage.data[i]) << "pixel " << i;
    ASSERT_LE(summed.data[i], 1.0f) << "pixel " << i << " covered twice";
  }
  EXPECT_GT(Sum(whole->coverage), 0.9 * M_PI * 25 * 25);
}

TEST(RenderTest, DepthOfFrontoParallelAndTiltedPlane) {
  const double dist = 1.5;
  const Camera cam = FrontCamera(96, dist);
  RenderMesh plane = MakePlane(0.3f, 4);
  auto out = Render(plane, cam, nullptr, nullptr, RenderOptions());
  ASSERT_TRUE(out.ok()) << out.status();
  int covered = 0;
  for (int i = 0; i < 96 * 96; ++i) {
    if (!out->uv_mask.data[i]) continue;
    ++covered;
    ASSERT_NEAR(out->depth.data[i], dist, kMaxDepthError);
    ASSERT_NEAR(out->normals.data[i * 3 + 2], -1.0, 1e-5);  // facing the camera
  }
  EXPECT_GT(covered, 1000);

  // Tilt the plane 50 degrees about y: depth follows the ray-plane intersection.
  const Eigen::Matrix3f rot =
      Eigen::AngleAxisf(50 * M_PI / 180, Eigen::Vector3f::UnitY()).toRotationMatrix();
  RenderMesh tilted = plane;
  tilted.positions = rot * plane.positions;
  auto t = Render(tilted, cam, nullptr, nullptr, RenderOptions());
  ASSERT_TRUE(t.ok());
  const Eigen::Vector3d n_world = rot.cast<double>() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d n_cam = cam.cam_from_world.linear() * n_world;
  const Eigen::Vector3d o_cam = cam.cam_from_world.translation();  // plane passes origin
  covered = 0;
  for (int y = 0; y < 96; ++y) {
    for (int x = 0; x < 96; ++x) {
      if (!t->uv_mask.data[y * 96 + x] || t->coverage.data[y * 96 + x] < 1) continue;
      ++covered;
      const Eigen::Vector3d d((x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy, 1);
      const double z = n_cam.dot(o_cam) / n_cam.dot(d);
      ASSERT_NEAR(t->depth.data[y * 96 + x], z, kMaxDepthError) << x << "," << y;
    }
  }
  EXPECT_GT(covered, 500);
}

TEST(RenderTest, UvImageReproducesPerspectivePlaneMapping) {
  const double dist = 1.2;
  const float half = 0.35f;
  const Camera cam = FrontCamera(128, dist);
  RenderMesh plane = MakePlane(half, 3);
  // Tilted about x so the mapping is projective, which catches affine interpolation.
  const Eigen::Matrix3f rot =
      Eigen::AngleAxisf(-40 * M_PI / 180, Eigen::Vector3f::UnitX()).toRotationMatrix();
  plane.positions = rot * plane.positions;
  auto out = Render(plane, cam, nullptr, nullptr, RenderOptions());
  ASSERT_TRUE(out.ok()) << out.status();
  const Eigen::Isometry3d plane_from_cam =
      (cam.cam_from_world * Eigen::Isometry3d(rot.cast<double>())).inverse();
  int checked = 0;
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      const int i = y * 128 + x;
      if (!out->uv_mask.data[i] || out->coverage.data[i] < 1) continue;
      // Intersect the pixel ray with the plane z = 0 in plane coordinates.
      const Eigen::Vector3d d_cam((x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy, 1);
      const Eigen::Vector3d o = plane_from_cam.translation();
      const Eigen::Vector3d d = plane_from_cam.linear() * d_cam;
      const Eigen::Vector3d p = o - d * (o.z() / d.z());
      const double u = (p.x() + half) / (2 * half), v = (half - p.y()) / (2 * half);
      ASSERT_NEAR(out->uv.data[2 * i], u, kMaxUvError) << x << "," << y;
      ASSERT_NEAR(out->uv.data[2 * i + 1], v, kMaxUvError) << x << "," << y;
      ++checked;
    }
  }
  EXPECT_GT(checked, 3000);
}

TEST(RenderTest, LandmarkProjectionMatchesRenderedVertexAndOcclusion) {
  const double dist = 3;
  const Camera cam = FrontCamera(128, dist, 30);
  const RenderMesh sphere = MakeSphere(0.6f, 24, 48);
  // A small occluding square in front of the sphere's left half.
  RenderMesh occluder = MakePlane(0.15f, 1);
  occluder.positions.row(0).array() -= 0.3f;
  occluder.positions.row(2).array() += 1.0f;
  const RenderMesh mesh = Merge(sphere, occluder);
  // One landmark per sphere vertex, as a corner of one of its triangles.
  std::vector<SurfacePoint> landmarks;
  std::vector<int> vertex_of;
  std::vector<bool> seen(sphere.num_vertices(), false);
  for (int t = 0; t < sphere.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = sphere.triangles(k, t);
      if (seen[v]) continue;
      seen[v] = true;
      SurfacePoint sp;
      sp.triangle = t;
      sp.barycentric[k] = 1;
      landmarks.push_back(sp);
      vertex_of.push_back(v);
    }
  }
  auto out = Render(mesh, cam, nullptr, nullptr, RenderOptions(), landmarks);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->landmarks.size(), landmarks.size());
  const Eigen::Vector3d eye(0, 0, dist);
  int visible_checked = 0, incident_checked = 0, occluded_by_square = 0;
  for (size_t i = 0; i < landmarks.size(); ++i) {
    const int v = vertex_of[i];
    const Eigen::Vector3d p = sphere.positions.col(v).cast<double>();
    const ProjectedLandmark& lm = out->landmarks[i];
    const Eigen::Vector2d expect = cam.ProjectCam(cam.cam_from_world * p);
    ASSERT_NEAR(lm.pixel.x(), expect.x(), 1e-3);
    ASSERT_NEAR(lm.pixel.y(), expect.y(), 1e-3);
    const double facing = p.normalized().dot((eye - p).normalized());
    // Behind the square: the ray from the eye to the vertex passes through the square.
    const Eigen::Vector3d dir = p - eye;
    const double s = (1.0 - eye.z()) / dir.z();
    const Eigen::Vector3d hit = eye + s * dir;
    const bool behind_square = s > 0 && s < 1 && std::abs(hit.x() + 0.3) < 0.15 &&
                               std::abs(hit.y()) < 0.15;
    if (facing < -0.2) {
      EXPECT_FALSE(lm.visible) << "back vertex " << v;
    } else if (behind_square && facing > 0.2) {
      EXPECT_FALSE(lm.visible) << "vertex " << v << " behind the occluder";
      ++occluded_by_square;
    } else if (facing > 0.3) {
      ASSERT_TRUE(lm.visible) << "front vertex " << v;
      const int x = std::lround(lm.pixel.x()), y = std::lround(lm.pixel.y());
      const int tri = out->triangle_id.at(x, y)[0];
      ASSERT_GE(tri, 0);
      // A vertex near a pixel corner may be closer to a neighbour's sample area than to
      // its own triangles' at that pixel; away from corners its pixel shows its triangle.
      const bool near_centre =
          std::abs(lm.pixel.x() - x) < 0.35 && std::abs(lm.pixel.y() - y) < 0.35;
      if (near_centre) {
        ASSERT_TRUE(mesh.triangles(0, tri) == v || mesh.triangles(1, tri) == v ||
                    mesh.triangles(2, tri) == v)
            << "pixel of vertex " << v << " at " << lm.pixel.transpose() << " shows triangle "
            << tri;
        ++incident_checked;
      }
      // The surface point rendered there is within a pixel of the vertex.
      const float* b = out->barycentrics.at(x, y);
      Eigen::Vector3d q = Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k) {
        q += b[k] * mesh.positions.col(mesh.triangles(k, tri)).cast<double>();
      }
      const Eigen::Vector2d qp = cam.ProjectCam(cam.cam_from_world * q);
      EXPECT_LT((qp - expect).norm(), kMaxLandmarkSurfaceErrorPx);
      ++visible_checked;
    }
  }
  EXPECT_GT(visible_checked, 100);
  EXPECT_GT(incident_checked, 50);
  EXPECT_GT(occluded_by_square, 3);
}

TEST(RenderTest, ThreadsAndTilesGiveIdenticalResults) {
  const Camera cam = FrontCamera(100, 2.5, 35);
  RenderMesh mesh = MakeSphere(0.7f, 30, 60);
  const Eigen::Matrix3f rot =
      Eigen::AngleAxisf(0.4f, Eigen::Vector3f(1, 2, 0.5f).normalized()).toRotationMatrix();
  mesh.positions = rot * mesh.positions;
  const Texture tex = Checker(64, 8);
  RenderOptions a;
  a.num_threads = 1;
  a.tile_size = 512;
  RenderOptions b;
  b.num_threads = 4;
  b.tile_size = 8;
  auto ra = Render(mesh, cam, &tex, &RegionColors(), a);
  auto rb = Render(mesh, cam, &tex, &RegionColors(), b);
  ASSERT_TRUE(ra.ok() && rb.ok());
  EXPECT_EQ(ra->color.data, rb->color.data);
  EXPECT_EQ(ra->segmentation.data, rb->segmentation.data);
  EXPECT_EQ(ra->labels.data, rb->labels.data);
  EXPECT_EQ(ra->uv.data, rb->uv.data);
  EXPECT_EQ(ra->depth.data, rb->depth.data);
  EXPECT_EQ(ra->normals.data, rb->normals.data);
  EXPECT_EQ(ra->triangle_id.data, rb->triangle_id.data);
  EXPECT_EQ(ra->barycentrics.data, rb->barycentrics.data);
  // A reused Renderer gives the same result as a fresh one.
  Renderer renderer;
  RenderOutputs reused;
  ASSERT_TRUE(renderer.Render(mesh, FrontCamera(64, 2.5), &tex, &RegionColors(), b, {},
                              &reused).ok());
  ASSERT_TRUE(renderer.Render(mesh, cam, &tex, &RegionColors(), b, {}, &reused).ok());
  EXPECT_EQ(reused.color.data, rb->color.data);
  EXPECT_EQ(reused.triangle_id.data, rb->triangle_id.data);
}

TEST(RenderTest, NearPlaneClippingOfPlaneThroughCamera) {
  // A large floor under a camera looking slightly down: triangles cross the near plane
  // and the guard band; visible pixels still get the analytic depth.
  const Eigen::Isometry3d cam_from_world =
      LookAt({0, 0.5, 0}, {0, 0.3, -2}, {0, 1, 0});
  const Camera cam = Camera::FromFov(80, 60, 70, cam_from_world);
  RenderMesh floor = MakePlane(50.f, 2);
  floor.positions = Eigen::AngleAxisf(-M_PI / 2, Eigen::Vector3f::UnitX()).toRotationMatrix() *
                    floor.positions;  // now y = 0, facing +y
  auto out = Render(floor, cam, nullptr, nullptr, RenderOptions());
  ASSERT_TRUE(out.ok()) << out.status();
  const Eigen::Vector3d n_cam = cam_from_world.linear() * Eigen::Vector3d::UnitY();
  const Eigen::Vector3d o_cam = cam_from_world.translation();
  int covered = 0;
  for (int y = 0; y < 60; ++y) {
    for (int x = 0; x < 80; ++x) {
      if (!out->uv_mask.at(x, y)[0]) continue;
      ++covered;
      const Eigen::Vector3d d((x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy, 1);
      const double z = n_cam.dot(o_cam) / n_cam.dot(d);
      ASSERT_NEAR(out->depth.at(x, y)[0], z, 1e-3 * z) << x << "," << y;
    }
  }
  // The horizon is above the image centre: the lower part is floor.
  EXPECT_GT(covered, 80 * 30);
  EXPECT_LT(covered, 80 * 60);
}

// Compares against testdata/<name>.png, or writes it when AVATAR_UPDATE_GOLDENS is set.
void ExpectMatchesGolden(const ImageF& img, const std::string& name) {
  const std::string path = std::string(AVATAR_SOURCE_DIR) + "/common/render/testdata/" + name;
  if (std::getenv("AVATAR_UPDATE_GOLDENS") != nullptr) {
    auto png = EncodePng(img);
    ASSERT_TRUE(png.ok()) << png.status();
    ASSERT_TRUE(WriteFile(path, *png).ok());
  }
  auto bytes = ReadFile(path);
  ASSERT_TRUE(bytes.ok()) << bytes.status() << " (run with AVATAR_UPDATE_GOLDENS=1)";
  auto golden = DecodePng(*bytes);
  ASSERT_TRUE(golden.ok()) << golden.status();
  ASSERT_EQ(golden->width, img.width);
  ASSERT_EQ(golden->height, img.height);
  ASSERT_EQ(golden->channels, img.channels);
  double sum = 0;
  int outliers = 0;
  for (size_t i = 0; i < img.data.size(); ++i) {
    const double e = std::abs(golden->data[i] - std::clamp(img.data[i], 0.f, 1.f));
    sum += e;
    if (e > kGoldenMaxPixelError) ++outliers;
  }
  EXPECT_LT(sum / img.data.size(), kGoldenMaxMeanAbsError) << name;
  EXPECT_LE(outliers, kGoldenMaxOutlierFraction * img.data.size()) << name;
}

TEST(RenderGoldenTest, TexturedCubeColourAndSegmentation) {
  const Eigen::Isometry3d cam_from_world = LookAt({1.6, 1.2, 2.2}, {0, 0, 0}, {0, 1, 0});
  const Camera cam = Camera::FromFov(96, 96, 40, cam_from_world);
  const Texture tex = Checker(96, 12);
  RenderOptions opt;
  opt.background = {0.1f, 0.1f, 0.15f};
  auto out = Render(MakeCube(0.5f), cam, &tex, &RegionColors(), opt);
  ASSERT_TRUE(out.ok()) << out.status();
  ExpectMatchesGolden(out->color, "cube_color.png");
  ExpectMatchesGolden(out->segmentation, "cube_segmentation.png");
  // Three faces are visible: +x, +y, +z (regions 0, 2, 4) and the background.
  std::set<int> labels(out->labels.data.begin(), out->labels.data.end());
  EXPECT_EQ(labels, (std::set<int>{0, 2, 4, kBackgroundLabel}));
}

TEST(RenderGoldenTest, ShadedSphere) {
  const Camera cam = FrontCamera(64, 2.5, 35);
  auto out = Render(MakeSphere(0.6f, 16, 32), cam, nullptr, &RegionColors(), RenderOptions());
  ASSERT_TRUE(out.ok()) << out.status();
  ExpectMatchesGolden(out->color, "sphere_color.png");
  ExpectMatchesGolden(out->segmentation, "sphere_segmentation.png");
}

TEST(RenderTest, RejectsBadInput) {
  const Camera cam = FrontCamera(32, 2);
  RenderMesh mesh = MakePlane(0.5f, 1);
  RenderOptions opt;
  opt.supersampling = 0;
  auto r = Render(mesh, cam, nullptr, nullptr, opt);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("supersampling must be in 1..4"));

  mesh.triangles(1, 0) = 99;
  r = Render(mesh, cam, nullptr, nullptr, RenderOptions());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("references vertex 99"));

  mesh = MakeCube(0.5f);
  const std::vector<Eigen::Vector3f> two_colors = {{1, 0, 0}, {0, 1, 0}};
  r = Render(mesh, cam, nullptr, &two_colors, RenderOptions());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("only 2 region colours"));

  Camera bad = cam;
  bad.fx = -1;
  r = Render(mesh, bad, nullptr, nullptr, RenderOptions());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("focal lengths must be positive"));
}

TEST(TextureTest, FromImageAndBilinearSampling) {
  ImageU8 img(2, 1, 1);
  img.data = {0, 255};
  auto tex = TextureFromImage(img);
  ASSERT_TRUE(tex.ok()) << tex.status();
  float rgb[3];
  tex->Sample(0.5f, 0.5f, rgb);  // half-way between the two texel centres
  EXPECT_FLOAT_EQ(rgb[0], 0.5f);
  EXPECT_FLOAT_EQ(rgb[2], 0.5f);
  tex->Sample(0.0f, 0.5f, rgb);  // clamps at the border
  EXPECT_FLOAT_EQ(rgb[1], 0.0f);
  tex->Sample(std::nanf(""), 0.5f, rgb);  // NaN uv samples the border
  EXPECT_FLOAT_EQ(rgb[0], 0.0f);
  ImageU8 two(2, 2, 2);
  auto bad = TextureFromImage(two);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("1, 3 or 4 channels"));
}

TEST(ImageIoTest, SixteenBitPngRoundTrip) {
  ImageF img(7, 5, 3);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = std::fmod(i * 0.137f, 1.0f);
  auto png = EncodePng(img, 16);
  ASSERT_TRUE(png.ok()) << png.status();
  auto back = DecodePng(*png);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->data.size(), img.data.size());
  for (size_t i = 0; i < img.data.size(); ++i) {
    EXPECT_NEAR(back->data[i], img.data[i], 0.51 / 65535);
  }
  auto garbage = DecodePng("not a png");
  EXPECT_EQ(garbage.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(garbage.status().message(), HasSubstr("not a readable PNG"));
}

}  // namespace
}  // namespace avatar::render
