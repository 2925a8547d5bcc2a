#include "densesfm/matching/retrieval.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/core.hpp>

#include "densesfm/util/error.h"

namespace densesfm {

void RetrievalOptions::Check() const {
  DENSESFM_CHECK_OPTION("retrieval", num_words >= 2);
  DENSESFM_CHECK_OPTION("retrieval", max_training_descriptors >= num_words);
  DENSESFM_CHECK_OPTION("retrieval", kmeans_iterations >= 1);
}

cv::Mat TrainVocabulary(const std::vector<cv::Mat>& descriptors, const RetrievalOptions& options) {
  options.Check();
  size_t total = 0;
  int cols = 0;
  for (const cv::Mat& d : descriptors) {
    total += d.rows;
    if (d.rows > 0) cols = d.cols;
  }
  if (total < static_cast<size_t>(options.num_words)) {
    ThrowError("retrieval: {} descriptors over {} images, fewer than the {} visual words", total,
               descriptors.size(), options.num_words);
  }
  // Every stride-th descriptor of every image, so each image contributes in
  // proportion to its features.
  const size_t stride = std::max<size_t>(1, total / options.max_training_descriptors);
  cv::Mat sample(0, cols, CV_32F);
  for (const cv::Mat& d : descriptors) {
    for (int r = 0; r < d.rows; r += static_cast<int>(stride)) sample.push_back(d.row(r));
  }
  // k-means++ draws from the thread's OpenCV generator: seeded here for a
  // deterministic vocabulary, and restored after.
  cv::Mat labels, centres;
  const uint64_t saved_state = cv::theRNG().state;
  cv::theRNG().state = options.seed ^ 0x766c6164ull;
  cv::kmeans(sample, options.num_words, labels,
             cv::TermCriteria(cv::TermCriteria::MAX_ITER, options.kmeans_iterations, 0), 1,
             cv::KMEANS_PP_CENTERS, centres);
  cv::theRNG().state = saved_state;
  return centres;
}

cv::Mat VladDescriptor(const cv::Mat& descriptors, const cv::Mat& vocabulary) {
  const int words = vocabulary.rows, dims = vocabulary.cols;
  cv::Mat vlad = cv::Mat::zeros(words, dims, CV_32F);
  if (descriptors.rows == 0) return vlad.reshape(1, 1);
  // Nearest word by the largest d.c - |c|^2 / 2 (one GEMM).
  cv::Mat scores = descriptors * vocabulary.t();
  cv::Mat half_norms(1, words, CV_32F);
  for (int w = 0; w < words; ++w) {
    half_norms.at<float>(0, w) =
        0.5f * static_cast<float>(vocabulary.row(w).dot(vocabulary.row(w)));
  }
  for (int r = 0; r < descriptors.rows; ++r) {
    const float* s = scores.ptr<float>(r);
    const float* h = half_norms.ptr<float>(0);
    int best = 0;
    for (int w = 1; w < words; ++w) {
      if (s[w] - h[w] > s[best] - h[best]) best = w;
    }
    vlad.row(best) += descriptors.row(r) - vocabulary.row(best);
  }
  for (int w = 0; w < words; ++w) {
    const double norm = cv::norm(vlad.row(w));
    if (norm > 0) vlad.row(w) /= norm;
  }
  vlad = vlad.reshape(1, 1);
  for (int c = 0; c < vlad.cols; ++c) {
    float& v = vlad.at<float>(0, c);
    v = std::copysign(std::sqrt(std::abs(v)), v);
  }
  const double norm = cv::norm(vlad);
  if (norm > 0) vlad /= norm;
  return vlad;
}

std::vector<std::vector<int>> NearestImages(const cv::Mat& vlad, int k) {
  const int n = vlad.rows;
  const cv::Mat similarity = vlad * vlad.t();
  std::vector<std::vector<int>> nearest(n);
  std::vector<int> order;
  for (int i = 0; i < n; ++i) {
    order.resize(n);
    std::iota(order.begin(), order.end(), 0);
    order.erase(order.begin() + i);
    const float* s = similarity.ptr<float>(i);
    const int count = std::min<int>(k, static_cast<int>(order.size()));
    std::partial_sort(order.begin(), order.begin() + count, order.end(),
                      [s](int a, int b) { return s[a] > s[b] || (s[a] == s[b] && a < b); });
    nearest[i].assign(order.begin(), order.begin() + count);
  }
  return nearest;
}

}  // namespace densesfm
