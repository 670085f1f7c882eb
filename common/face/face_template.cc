// Stand-in 68-marker template (see face_template.h for the derivation summary).
#include "common/face/face_template.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace avatar::face {
namespace {

// dlib's mean face shape: `initial_shape` of shape_predictor_68_face_landmarks.dat
// (dlib 19.x, Debian libdlib-data), read with dlib::deserialize (int version, then
// matrix<float,0,1> of 136 values) and printed to 4 decimals. Units: the unit box of the
// HOG detector rectangle that the predictor was trained with.
constexpr double kDlibMeanShape[kNumLandmarks][2] = {
    {0.0294, 0.3219}, {0.0326, 0.4464}, {0.0459, 0.5704}, {0.0718, 0.6920},
    {0.1203, 0.8050}, {0.1947, 0.9029}, {0.2858, 0.9846}, {0.3863, 1.0502},
    {0.5000, 1.0697}, {0.6137, 1.0502}, {0.7142, 0.9846}, {0.8053, 0.9029},
    {0.8797, 0.8050}, {0.9282, 0.6920}, {0.9541, 0.5704}, {0.9674, 0.4464},
    {0.9706, 0.3219}, {0.1192, 0.2309}, {0.1775, 0.1784}, {0.2598, 0.1627},
    {0.3451, 0.1749}, {0.4249, 0.2081}, {0.5751, 0.2081}, {0.6550, 0.1749},
    {0.7402, 0.1627}, {0.8225, 0.1784}, {0.8809, 0.2309}, {0.5000, 0.3055},
    {0.5000, 0.3857}, {0.5000, 0.4652}, {0.5000, 0.5470}, {0.4045, 0.6023},
    {0.4504, 0.6192}, {0.5000, 0.6337}, {0.5497, 0.6192}, {0.5955, 0.6023},
    {0.2139, 0.3156}, {0.2647, 0.2863}, {0.3259, 0.2872}, {0.3794, 0.3276},
    {0.3221, 0.3378}, {0.2612, 0.3370}, {0.6207, 0.3276}, {0.6742, 0.2872},
    {0.7353, 0.2863}, {0.7862, 0.3156}, {0.7388, 0.3370}, {0.6780, 0.3378},
    {0.3171, 0.7511}, {0.3844, 0.7242}, {0.4525, 0.7103}, {0.5000, 0.7220},
    {0.5475, 0.7103}, {0.6156, 0.7242}, {0.6829, 0.7511}, {0.6178, 0.8169},
    {0.5516, 0.8460}, {0.5000, 0.8515}, {0.4484, 0.8460}, {0.3823, 0.8169},
    {0.3452, 0.7547}, {0.4519, 0.7499}, {0.5000, 0.7550}, {0.5481, 0.7499},
    {0.6548, 0.7547}, {0.5490, 0.7857}, {0.5000, 0.7916}, {0.4510, 0.7857},
};

// Depth in front of the inner-eye-corner plane (mm, + = toward the camera), from
// anthropometric proportions of an adult face (profile relations after Farkas,
// "Anthropometry of the Head and Face", 1994): sellion ~12 mm, pronasale ~36 mm and
// subnasale ~20 mm in front of the endocanthion; exocanthion ~18 mm behind it; lips
// 18-22 mm in front at the midline receding to ~2 mm at the mouth corners; brow ridge
// slightly in front medially, receding laterally. The jaw line (0-16) is generated below.
constexpr double kFrontDepthMm[kNumLandmarks] = {
    // 0-16 jaw: placeholder, filled by JawDepth().
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    // 17-21 right brow (outer -> inner), 22-26 left brow (inner -> outer)
    -14, -5, 2, 6, 8, 8, 6, 2, -5, -14,
    // 27-30 nose bridge: sellion -> pronasale
    12, 20, 28, 36,
    // 31-35 nose base: alare, -, subnasale, -, alare
    8, 15, 20, 15, 8,
    // 36-41 right eye: outer, upper outer, upper inner, inner, lower inner, lower outer
    -18, -4, 2, 0, 1, -5,
    // 42-47 left eye: inner, upper inner, upper outer, outer, lower outer, lower inner
    0, 2, -4, -18, -5, 1,
    // 48-59 outer lip: corner, upper ..., labrale superius (51), ..., corner (54), lower
    2, 13, 20, 22, 20, 13, 2, 11, 17, 19, 17, 11,
    // 60-67 inner lip: corner, upper, upper mid (62), upper, corner, lower ..., lower mid
    4, 16, 18, 16, 4, 15, 17, 15,
};

// Jaw contour depth: +5 mm at the menton (8), receding quadratically with the lateral
// offset to -85 mm at the contour ends (0, 16) near the ears (tragion lies ~80-100 mm
// behind the eye plane).
double JawDepth(double box_x) {
  const double u = std::abs(box_x - 0.5) / (0.5 - kDlibMeanShape[0][0]);
  return 5.0 - 90.0 * u * u;
}

constexpr double kBiocularWidthMm = 90.0;  // ex-ex, landmarks 36-45

}  // namespace

const std::vector<PartGroup>& ExpressionPartGroups() {
  static const auto* groups = new std::vector<PartGroup>{
      {"right_eye_brow", {17, 18, 19, 20, 21, 36, 37, 38, 39, 40, 41}},
      {"left_eye_brow", {22, 23, 24, 25, 26, 42, 43, 44, 45, 46, 47}},
      {"mouth", {48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59,
                 60, 61, 62, 63, 64, 65, 66, 67}},
  };
  return *groups;
}

int ExpressionFeatureSize() {
  int n = 0;
  for (const PartGroup& g : ExpressionPartGroups()) n += 2 * static_cast<int>(g.indices.size());
  return n;
}

Landmarks2d FaceTemplate::Frontal2d() const {
  Landmarks2d out;
  for (int i = 0; i < kNumLandmarks; ++i) out[i] = markers_head[i].head<2>();
  return out;
}

absl::Status FaceTemplate::Validate() const {
  for (int i = 0; i < kNumLandmarks; ++i) {
    if (!markers_head[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("face template '", name, "': marker ", i,
                                                     " is not finite"));
    }
  }
  const double biocular = (markers_head[45] - markers_head[36]).head<2>().norm();
  if (!(biocular > 1e-6)) {
    return absl::InvalidArgumentError(
        absl::StrCat("face template '", name, "': outer eye corners 36 and 45 coincide"));
  }
  // The nose tip must be nearer the camera (more negative z) than the eye corners, or the
  // yaw sign of the pose fit flips.
  if (!(markers_head[30].z() < 0.5 * (markers_head[36].z() + markers_head[45].z()))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "face template '", name,
        "': nose tip (marker 30) is not in front of the eye corners; expected head frame "
        "with z away from the camera"));
  }
  return absl::OkStatus();
}

FaceTemplate FaceTemplateFromHeadMarkers(const std::array<Eigen::Vector3d, kNumLandmarks>& markers_head_m,
                                         std::string name) {
  FaceTemplate t;
  t.name = std::move(name);
  for (int i = 0; i < kNumLandmarks; ++i) {
    const Eigen::Vector3d& m = markers_head_m[i];
    t.markers_head[i] = 1000.0 * Eigen::Vector3d(m.x(), -m.y(), -m.z());
  }
  return t;
}

const Landmarks2d& DlibMeanShapeBox() {
  static const Landmarks2d* shape = [] {
    auto* s = new Landmarks2d;
    for (int i = 0; i < kNumLandmarks; ++i) (*s)[i] = {kDlibMeanShape[i][0], kDlibMeanShape[i][1]};
    return s;
  }();
  return *shape;
}

FaceTemplate StandInFaceTemplate() {
  FaceTemplate t;
  t.name = "stand-in: dlib mean shape x/y + anthropometric depth (face_template.cc)";
  const double mm_per_box =
      kBiocularWidthMm / (kDlibMeanShape[45][0] - kDlibMeanShape[36][0]);
  // Origin between the inner eye corners 39 and 42.
  const double ox = 0.5 * (kDlibMeanShape[39][0] + kDlibMeanShape[42][0]);
  const double oy = 0.5 * (kDlibMeanShape[39][1] + kDlibMeanShape[42][1]);
  for (int i = 0; i < kNumLandmarks; ++i) {
    const double front = i <= 16 ? JawDepth(kDlibMeanShape[i][0]) : kFrontDepthMm[i];
    t.markers_head[i] = {(kDlibMeanShape[i][0] - ox) * mm_per_box,
                         (kDlibMeanShape[i][1] - oy) * mm_per_box, -front};
  }
  return t;
}

}  // namespace avatar::face
