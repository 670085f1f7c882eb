// Test/benchmark-only: two synthetic image domains of the same "toy face" geometry (head
// ellipse, eyes, mouth) under a pose (position, roll, mouth opening). Domain A is shaded
// and textured ("real"), domain B flat-coloured on black, as the product's segmentation
// renders are ("segmentation render"), so a deepfake must learn the correspondence A <-> B
// without paired samples. Header-only.
//
// B's background was white until session 7, and the swap then landed on the wrong pose
// (nearest its own pose 0/24, pairwise 0.17-0.20, i.e. worse than chance). Our reading: with
// the head darker than its background in B and lighter in A, every edge had the opposite
// sign in the two domains, so the shared encoder's features did not correspond and the latent
// GAN matched the two (symmetric) pose distributions some other way. On black, the only
// change, the same training gives 17-22 / 24, pairwise 0.98-1.00 (deepfake_quality_test,
// seeds 1-4).
#ifndef AVATAR_COMMON_DEEPFAKE_TOY_DOMAINS_H_
#define AVATAR_COMMON_DEEPFAKE_TOY_DOMAINS_H_

#include <cmath>
#include <random>
#include <vector>

#include "opencv2/core.hpp"
#include "opencv2/imgproc.hpp"

namespace avatar::deepfake::testing {

struct ToyPose {
  double dx = 0, dy = 0;  // head centre offset, fraction of the side
  double roll_deg = 0;
  double mouth = 0.5;     // 0 closed .. 1 open
};

inline ToyPose RandomToyPose(std::mt19937& rng) {
  std::uniform_real_distribution<double> off(-0.12, 0.12), roll(-35, 35), mouth(0, 1);
  ToyPose p;
  p.dx = off(rng);
  p.dy = off(rng);
  p.roll_deg = roll(rng);
  p.mouth = mouth(rng);
  return p;
}

enum class ToyStyle { kA, kB };

// BGR image of side res; drawn 4x supersampled for anti-aliasing. If mask is non-null it
// receives the head region (255 inside).
inline cv::Mat DrawToyFace(const ToyPose& p, int res, ToyStyle style, cv::Mat* mask = nullptr) {
  const int s = 4 * res;
  cv::Mat img(s, s, CV_8UC3);
  const bool a = style == ToyStyle::kA;
  if (a) {
    for (int y = 0; y < s; ++y) {  // dark blue vertical gradient with fine stripes
      const int stripe = ((y / (s / 16)) % 2) * 18;
      img.row(y).setTo(cv::Scalar(90 + 60 * y / s + stripe, 40 + stripe / 2, 30));
    }
  } else {
    img.setTo(cv::Scalar(0, 0, 0));  // common/render's default background
  }
  const cv::Point2d c(s * (0.5 + p.dx), s * (0.5 + p.dy));
  const double t = p.roll_deg * M_PI / 180.0;
  // Head-frame offset (u right, v down) -> image point.
  auto at = [&](double u, double v) {
    return cv::Point(static_cast<int>(c.x + s * (u * std::cos(t) - v * std::sin(t))),
                     static_cast<int>(c.y + s * (u * std::sin(t) + v * std::cos(t))));
  };
  const cv::Size head(static_cast<int>(0.26 * s), static_cast<int>(0.34 * s));
  if (a) {
    for (int i = 0; i < 6; ++i) {  // radial shading: lighter towards the upper left
      const double f = 1.0 - i * 0.14;
      cv::ellipse(img, at(-0.03 * i / 6, -0.04 * i / 6),
                  cv::Size(static_cast<int>(head.width * f), static_cast<int>(head.height * f)),
                  p.roll_deg, 0, 360, cv::Scalar(100 + 12 * i, 140 + 12 * i, 190 + 10 * i),
                  cv::FILLED);
    }
  } else {
    cv::ellipse(img, c, head, p.roll_deg, 0, 360, cv::Scalar(40, 190, 40), cv::FILLED);
  }
  const cv::Scalar eye_colour = a ? cv::Scalar(245, 245, 245) : cv::Scalar(220, 60, 0);
  for (double u : {-0.1, 0.1}) {
    cv::ellipse(img, at(u, -0.08), cv::Size(s * 0.055, s * 0.035), p.roll_deg, 0, 360,
                eye_colour, cv::FILLED);
    if (a) cv::circle(img, at(u, -0.08), static_cast<int>(s * 0.022), cv::Scalar(40, 30, 20),
                      cv::FILLED);
  }
  const int mouth_h = static_cast<int>(s * (0.012 + 0.05 * p.mouth));
  cv::ellipse(img, at(0, 0.16), cv::Size(static_cast<int>(s * 0.1), mouth_h), p.roll_deg, 0,
              360, a ? cv::Scalar(50, 40, 150) : cv::Scalar(0, 0, 230), cv::FILLED);
  if (!a) {  // nose marker, only in the segmentation style
    cv::circle(img, at(0, 0.04), static_cast<int>(s * 0.025), cv::Scalar(0, 200, 255),
               cv::FILLED);
  }
  cv::Mat out;
  cv::resize(img, out, cv::Size(res, res), 0, 0, cv::INTER_AREA);
  if (mask != nullptr) {
    cv::Mat m(s, s, CV_8UC1, cv::Scalar(0));
    cv::ellipse(m, c, head, p.roll_deg, 0, 360, cv::Scalar(255), cv::FILLED);
    cv::resize(m, *mask, cv::Size(res, res), 0, 0, cv::INTER_AREA);
  }
  return out;
}

inline std::vector<cv::Mat> DrawToyFaces(const std::vector<ToyPose>& poses, int res,
                                         ToyStyle style) {
  std::vector<cv::Mat> out;
  for (const ToyPose& p : poses) out.push_back(DrawToyFace(p, res, style));
  return out;
}

inline std::vector<ToyPose> RandomToyPoses(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<ToyPose> out;
  for (int i = 0; i < n; ++i) out.push_back(RandomToyPose(rng));
  return out;
}

}  // namespace avatar::deepfake::testing

#endif  // AVATAR_COMMON_DEEPFAKE_TOY_DOMAINS_H_
