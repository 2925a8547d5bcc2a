#pragma once
// Image retrieval for pair selection on large sets: VLAD global descriptors
// (Jégou et al., CVPR 2010) over the RootSIFT features pair selection already
// extracts. A k-means vocabulary is trained on a sample of the set's own
// descriptors; each image's residuals to their nearest visual word are summed
// per word, each word's sum is L2-normalised (intra-normalisation), the vector
// is power-normalised (signed square root) and L2-normalised. Images are
// ranked by the dot product of their descriptors, one GEMM for the whole set.

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace densesfm {

struct RetrievalOptions {
  int num_words = 64;
  // Descriptors sampled (evenly over the images) to train the vocabulary.
  int max_training_descriptors = 100000;
  int kmeans_iterations = 15;
  uint64_t seed = 0;
  void Check() const;
};

// Visual words: CV_32F rows (num_words x descriptor length).
cv::Mat TrainVocabulary(const std::vector<cv::Mat>& descriptors, const RetrievalOptions& options);

// One row of unit L2 norm (num_words * descriptor length); zero for an image
// without descriptors.
cv::Mat VladDescriptor(const cv::Mat& descriptors, const cv::Mat& vocabulary);

// For every image (row of `vlad`), the indices of the `k` most similar other
// images, most similar first.
std::vector<std::vector<int>> NearestImages(const cv::Mat& vlad, int k);

}  // namespace densesfm
