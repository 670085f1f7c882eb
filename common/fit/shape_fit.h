// Personalises the template head to one person from 68 landmarks on many frames (METHOD.md
// §5.1 stage 1): one shared smooth deformation (anisotropic scale + a mirror-symmetric
// compact-support RBF field anchored at the 68 markers), alternating with per-frame poses.
#ifndef AVATAR_COMMON_FIT_SHAPE_FIT_H_
#define AVATAR_COMMON_FIT_SHAPE_FIT_H_

#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/fit/rigid_fit.h"
#include "common/head/head_mesh.h"
#include "common/util/cancel.h"

namespace avatar::fit {

struct FrameLandmarks {
  Landmarks68 landmarks_px;  // dlib order, pixels, image y down
  int width = 0;             // image size in pixels
  int height = 0;
  double weight = 1.0;       // relative weight (e.g. < 1 for frames with some expression)
};

struct ShapeFitOptions {
  // Per-frame pose fit; its landmark set is also the shape's data term. Default: all 68
  // but the inner lips (the jaw line slides on the silhouette).
  RigidFitOptions rigid = [] {
    RigidFitOptions o;
    o.landmarks = AllButInnerLips();
    return o;
  }();
  int min_frames = 3;            // fewer usable frames: INVALID_ARGUMENT
  int rounds = 4;                // alternations: shape given poses, then poses given shape
  int gauss_newton_steps = 3;    // linearised solves per shape step
  // Wendland C2 support radius of each anchor's displacement kernel (head frame, metres):
  // the field is exactly zero further than this from every marker, so the skull and neck
  // follow only the global scale.
  double rbf_radius_m = 0.05;
  // Tikhonov weights on the coefficients, with displacements in units of the template's
  // inter-ocular distance and the data term the weighted mean over frames of the squared
  // landmark residuals in units of each frame's inter-ocular distance.
  double lambda_displacement = 0.02;
  // Extra factor on the depth (Z) coefficients: depth is seen only through yaw.
  double depth_lambda_factor = 2.0;
  double lambda_scale = 0.2;     // on (sx-1, sy-1, sz-1); sz also gets depth_lambda_factor
  // Membrane term on the field: mean over the mesh edges it reaches of the squared
  // relative length change |d_a - d_b|^2 / |a - b|^2 (keeps lips, jaw and the neck band under
  // it from being squeezed or stretched by local pulls; no folds).
  double lambda_strain = 2.0;
  bool symmetric = true;         // mirror-symmetric field and scale about the X = 0 plane
  // A frame whose template fit is worse than this (rms / inter-ocular) is dropped as a
  // landmark failure.
  double max_frame_rms_iod = 0.2;
  absl::Status Validate() const;
};

struct ShapeFitReport {
  int frames_in = 0;
  int frames_used = 0;
  // Mean over used frames of RigidFit::rms_iod: template with each frame's own best pose,
  // and the fitted shape with its poses.
  double rms_iod_before = 0.0;
  double rms_iod_after = 0.0;
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();  // (sx, sy, sz)
  double mean_displacement_m = 0.0;  // |fitted - template| over vertices, scale included
  double max_displacement_m = 0.0;
  double max_field_m = 0.0;          // largest RBF (non-scale) displacement
  // Mesh health vs the template: triangles whose normal turned over (non-degenerate ones),
  // and the range of edge-length ratios fitted / template.
  int flipped_triangles = 0;
  double min_edge_ratio = 1.0;
  double max_edge_ratio = 1.0;
};

struct ShapeFit {
  Eigen::Matrix3Xf positions;     // personalised vertices, topology of the input mesh
  std::vector<RigidFit> frames;   // per input frame (empty camera for dropped frames)
  std::vector<bool> frame_used;
  ShapeFitReport report;
};

// INVALID_ARGUMENT for bad options, fewer than min_frames frames, any frame with a zero-size
// image or non-finite landmarks, or a mesh without the MediaPipe vertices / mirror table;
// FAILED_PRECONDITION when fewer than min_frames frames survive max_frame_rms_iod;
// CANCELLED when `cancel` fires. progress(fraction, message) after each round.
absl::StatusOr<ShapeFit> FitShape(const head::HeadMesh& mesh,
                                  const std::vector<FrameLandmarks>& frames,
                                  const ShapeFitOptions& options = {},
                                  const CancelToken* cancel = nullptr,
                                  const ProgressFn& progress = {});

}  // namespace avatar::fit

#endif  // AVATAR_COMMON_FIT_SHAPE_FIT_H_
