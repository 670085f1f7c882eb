// The data side of the learned regressor (METHOD.md §9) in a TrackMotion job: the synthetic
// embedding e = E(D_S(E(I))) of aligned crops, training labels seen from the aligned crop's
// camera (pose, normalised landmarks), and a prediction turned back into a frame's head pose
// (rotation from the regressor, translation from its own landmarks).
#ifndef AVATAR_SERVICES_MOTION_REGRESS_DATA_H_
#define AVATAR_SERVICES_MOTION_REGRESS_DATA_H_

#include <array>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "common/deepfake/model.h"
#include "common/face/aligned_crop.h"
#include "common/fit/marker_calibration.h"
#include "common/fit/rigid_fit.h"
#include "common/head/head_mesh.h"
#include "common/motion/performance.h"
#include "common/motion/segset_dataset.h"
#include "common/objstore/object_store.h"
#include "common/util/cancel.h"
#include "common/regress/regressor.h"
#include "common/rig/rig.h"

namespace avatar {

// What the regressor reads of a crop I.
enum class EmbeddingKind {
  kSwap,          // e = E(D_S(E(I))) (METHOD.md §9)
  kSwapAndInput,  // [E(D_S(E(I))), E(I)]: the first pass's latent too (2 x latent_dim)
};

// e = E(D_S(E(I))) for each crop (any size; resized to the model's resolution): the real
// frame is first translated into the segmentation domain, whose latent is what both
// training sets share; kSwapAndInput appends E(I), which the chain computes anyway.
// Batches of batch_size. streams > 1 runs that many batches at once, each on its own thread
// (rows come back in the crops' order); give such a model num_threads = 1, so each stream is
// one torch thread on one core. On the 2-vCPU VM two single-threaded streams ran a median
// 10 % faster than one two-threaded chain at 128² and 21 % at 64² (docs/PERFORMANCE.md,
// session 18).
// INVALID_ARGUMENT for batch_size or streams < 1.
absl::StatusOr<regress::Embeddings> SegmentationEmbeddings(
    const deepfake::DeepfakeModel& model, const std::vector<cv::Mat>& crops, int batch_size = 32,
    EmbeddingKind kind = EmbeddingKind::kSwap, int streams = 1);

// The chain's streams for `streams` (0: one per core) and the torch threads the deepfake
// model should then be loaded with (1 with several streams; 0, all cores, with one).
int ChainStreams(int streams);
int ChainModelThreads(int streams);

// The kind a trained regressor reads, from its input width against the deepfake's latent;
// FAILED_PRECONDITION when it is neither (a regressor of another deepfake).
absl::StatusOr<EmbeddingKind> EmbeddingKindOf(int regressor_embedding_dim,
                                              const deepfake::DeepfakeModel& model);

// The aligned crop's in-plane rotation as a camera rotation: crop_cam_from_head =
// CropRotation(image_from_crop) * cam_from_head (motion_stages' CropCamera uses the same).
Eigen::Matrix3d CropRotation(const face::Similarity2d& image_from_crop);

// Pose label of a head whose cam_from_head rotation is known, as the aligned crop's camera
// sees it (performance convention: pitch/yaw/roll of parent_from_head).
void CropPose(const Eigen::Matrix3d& cam_from_head, const face::Similarity2d& image_from_crop,
              double* pitch_deg, double* yaw_deg, double* roll_deg);

// Image-pixel landmarks -> crop coordinates normalised to [0, 1] ((x + 0.5) / crop_px).
regress::NormalizedLandmarks CropLandmarks(const face::Landmarks2d& image_px,
                                           const face::Similarity2d& image_from_crop,
                                           int crop_px);

// A synthetic sample aligned exactly like the real crops (the similarity that takes its
// projected landmarks onto the head face template, as the train stage aligns them), with
// its regressor labels: pose seen from the crop camera, weights, landmarks in the crop.
struct AlignedSynthetic {
  cv::Mat crop;  // 8-bit BGR, crop_px square
  regress::SyntheticExample label;
};
// The crop is aligned by `landmarks` (the rig's markers, as the deepfake was trained);
// the landmark label is `label_px` when given (image pixels), else the same markers.
absl::StatusOr<AlignedSynthetic> AlignSynthetic(const cv::Mat& image_bgr,
                                                const std::vector<render::ProjectedLandmark>& landmarks,
                                                const Eigen::Matrix3d& cam_from_head,
                                                const Eigen::VectorXf& weights,
                                                const face::FaceTemplate& tmpl, int crop_px,
                                                const face::Landmarks2d* label_px = nullptr);

// Where the detector would put a sample's 68 landmarks: its head-frame markers moved by the
// avatar's marker calibration at the sample's jawOpen, projected by its camera (image
// pixels). With a zero calibration, the sample's own projected markers.
face::Landmarks2d CalibratedLandmarks(const motion::SegSampleInfo& sample,
                                      const fit::MarkerCalibration& calibration);

// Every sample of a stored segmentation set (images read from the store). With a non-zero
// `label_calibration` the landmark labels are CalibratedLandmarks (the detector's definition
// the real frames' labels use); crops are aligned by the plain markers either way.
absl::StatusOr<std::vector<AlignedSynthetic>> AlignSegSet(
    ObjectStore* store, const motion::SegSetDataset& dataset, int crop_px,
    const CancelToken* cancel = nullptr, const fit::MarkerCalibration* label_calibration = nullptr);

// Turns predictions for frames into frame solves. Holds the rig and marker tables.
class PredictionToFrame {
 public:
  // mesh and rig must outlive this object. `calibration`: the marker calibration the
  // regressor's landmark labels were made with (AlignSegSet), so the predicted landmarks are
  // matched to the same calibrated markers; zero for plain markers.
  static absl::StatusOr<PredictionToFrame> Create(
      const head::HeadMesh& mesh, const rig::Rig& rig, double fov_x_deg,
      const fit::MarkerCalibration& calibration = fit::MarkerCalibration());
  // The frame's cam_from_head: rotation = the prediction in the crop camera, rotated back
  // into the frame's camera (in-plane crop rotation, then the off-axis ray to the head);
  // translation = least squares of the predicted rigid landmarks (mapped to image pixels)
  // under that rotation. Fills pose + weights of *out (face_found = true).
  absl::Status Convert(const regress::Prediction& prediction,
                       const face::Similarity2d& image_from_crop, int crop_px, int width,
                       int height, motion::FrameSolve* out) const;

 private:
  PredictionToFrame(const head::HeadMesh& mesh, const rig::Rig& rig, double fov_x_deg);
  const head::HeadMesh* mesh_;
  const rig::Rig* rig_;
  double fov_x_deg_;
  fit::RigidFitContext context_;
  fit::MarkerCalibration calibration_;
};

}  // namespace avatar

#endif  // AVATAR_SERVICES_MOTION_REGRESS_DATA_H_
