// Named curves of the MediaPipe canonical face mesh (468 vertices), as vertex chains. Source:
// MediaPipe's face_mesh_connections (FACEMESH_LIPS, _LEFT_EYE, ...), checked against the mesh
// by face_topology_test. "Right" = subject's right = -X in the head frame.
#ifndef AVATAR_COMMON_HEAD_FACE_TOPOLOGY_H_
#define AVATAR_COMMON_HEAD_FACE_TOPOLOGY_H_

#include <array>

namespace avatar::head::topo {

constexpr int kNumCanonicalVertices = 468;
constexpr int kNumCanonicalTriangles = 898;

// Lips, corner to corner (right corner first).
constexpr std::array<int, 11> kLipOuterUpper = {61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291};
constexpr std::array<int, 11> kLipOuterLower = {61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291};
constexpr std::array<int, 11> kLipInnerUpper = {78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308};
constexpr std::array<int, 11> kLipInnerLower = {78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308};
// Mesh paths joining outer and inner lip corners: they split upper from lower lip.
constexpr std::array<int, 4> kLipCornerRight = {61, 76, 62, 78};
constexpr std::array<int, 4> kLipCornerLeft = {291, 306, 292, 308};

// Eyelid contours, outer corner to inner corner.
constexpr std::array<int, 9> kEyeRightUpper = {33, 246, 161, 160, 159, 158, 157, 173, 133};
constexpr std::array<int, 9> kEyeRightLower = {33, 7, 163, 144, 145, 153, 154, 155, 133};
constexpr std::array<int, 9> kEyeLeftUpper = {263, 466, 388, 387, 386, 385, 384, 398, 362};
constexpr std::array<int, 9> kEyeLeftLower = {263, 249, 390, 373, 374, 380, 381, 382, 362};

// Brows, outer end to inner end; the ends are joined by mesh edges (70-46, 107-55, ...).
constexpr std::array<int, 5> kBrowRightUpper = {70, 63, 105, 66, 107};
constexpr std::array<int, 5> kBrowRightLower = {46, 53, 52, 65, 55};
constexpr std::array<int, 5> kBrowLeftUpper = {300, 293, 334, 296, 336};
constexpr std::array<int, 5> kBrowLeftLower = {276, 283, 282, 295, 285};

// Nose: mid-line ridge from between the eyes to the subnasale, and the closed outline of the
// lower nose (tip, alae, nostrils).
constexpr std::array<int, 10> kNoseRidge = {168, 6, 197, 195, 5, 4, 1, 19, 94, 2};
constexpr std::array<int, 17> kNoseLowerLoop = {98, 97, 2, 326, 327, 294, 278, 344, 440,
                                                275, 4, 45, 220, 115, 48, 64, 98};

// Face outline (the open boundary of the canonical mesh), closed loop starting at the top of
// the forehead and running over the subject's left side first.
constexpr std::array<int, 37> kFaceOval = {
    10,  338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377, 152,
    148, 176, 149, 150, 136, 172, 58,  132, 93,  234, 127, 162, 21,  54,  103, 67,  109, 10};
// Right half of the jaw line: ear-top (127) down to the chin (152). Mirror for the left.
constexpr std::array<int, 12> kJawRight = {127, 234, 93, 132, 58, 172, 136, 150, 149, 176, 148,
                                           152};
constexpr std::array<int, 12> kJawLeft = {356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377,
                                          152};

// Single points.
constexpr int kNoseTip = 4;         // most anterior nose vertex (pronasale)
constexpr int kSubnasale = 2;
constexpr int kNasion = 168;
constexpr int kChin = 152;          // menton
constexpr int kForeheadTop = 10;
constexpr int kUpperLipTop = 0;     // outer upper lip, mid-line
constexpr int kLowerLipBottom = 17;
constexpr int kUpperLipInner = 13;  // inner upper lip, mid-line
constexpr int kLowerLipInner = 14;
constexpr int kUpperLipMiddle = 11;  // inside the upper-lip band (seed for region fill)
constexpr int kLowerLipMiddle = 16;
constexpr int kMouthCornerRight = 61;
constexpr int kMouthCornerLeft = 291;
constexpr int kEyeRightUpperMid = 159;
constexpr int kEyeRightLowerMid = 145;
constexpr int kEyeLeftUpperMid = 386;
constexpr int kEyeLeftLowerMid = 374;
constexpr int kNoseLowerInside = 19;  // inside kNoseLowerLoop

}  // namespace avatar::head::topo

#endif  // AVATAR_COMMON_HEAD_FACE_TOPOLOGY_H_
