#include "densesfm/matching/match_images.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <regex>
#include <set>
#include <thread>
#include <unordered_set>

#include <opencv2/core.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/matching/epipm.h"
#include "densesfm/matching/image_loader.h"
#include "densesfm/matching/learned_matcher.h"
#include "densesfm/matching/retrieval.h"
#include "densesfm/matching/sampling.h"
#include "densesfm/matching/sparse_geometry.h"
#include "densesfm/matching/subpixel.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/progress.h"
#include "densesfm/util/string_util.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

// Failed pairs counted by reason: messages that differ only in their numbers
// and quoted names are one reason, shown with the range of each number:
// "12: only 9-29 F inliers (need 30)".
class FailureTally {
 public:
  void Add(const std::string& failure) {
    static const std::string kPrefix = "pair failed: ";
    static const std::regex kNumber("[0-9]+(\\.[0-9]+)?");
    static const std::regex kQuoted("'[^']*'");
    std::string text = StartsWith(failure, kPrefix) ? failure.substr(kPrefix.size()) : failure;
    text = std::regex_replace(text, kQuoted, "'...'");
    std::vector<double> numbers;
    for (auto it = std::sregex_iterator(text.begin(), text.end(), kNumber);
         it != std::sregex_iterator(); ++it) {
      numbers.push_back(std::stod(it->str()));
    }
    Reason& reason = reasons_[std::regex_replace(text, kNumber, "#")];
    ++reason.count;
    if (reason.low.empty()) reason.low = reason.high = numbers;
    for (size_t i = 0; i < numbers.size() && i < reason.low.size(); ++i) {
      reason.low[i] = std::min(reason.low[i], numbers[i]);
      reason.high[i] = std::max(reason.high[i], numbers[i]);
    }
  }

  // Most frequent first, e.g. "30: only 9-29 F inliers (need 30); 2: ...".
  std::string Summary() const {
    std::vector<std::pair<int, std::string>> lines;
    for (const auto& [pattern, reason] : reasons_) {
      std::string line;
      size_t number = 0;
      for (const char c : pattern) {
        if (c != '#' || number >= reason.low.size()) {
          line += c;
          continue;
        }
        const double low = reason.low[number], high = reason.high[number];
        line += low == high ? fmt::format("{:g}", low) : fmt::format("{:g}-{:g}", low, high);
        ++number;
      }
      lines.emplace_back(reason.count, fmt::format("{}: {}", reason.count, line));
    }
    std::stable_sort(lines.begin(), lines.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    std::string summary;
    for (const auto& [count, line] : lines) summary += (summary.empty() ? "" : "; ") + line;
    return summary;
  }

 private:
  struct Reason {
    int count = 0;
    std::vector<double> low, high;
  };
  std::map<std::string, Reason> reasons_;
};

// Loads each image once, on first use; failures are remembered (one warning).
class ImageCache {
 public:
  ImageCache(std::filesystem::path dir, int max_size) : dir_(std::move(dir)), max_size_(max_size) {}

  std::shared_ptr<const MatchImage> Get(const std::string& name) {
    std::call_once(Slot(name).once, [&] {
      auto image = LoadMatchImage(dir_, name, max_size_);
      if (image) Slot(name).image = std::make_shared<const MatchImage>(std::move(*image));
    });
    return Slot(name).image;
  }

 private:
  struct Entry {
    std::once_flag once;
    std::shared_ptr<const MatchImage> image;
  };
  Entry& Slot(const std::string& name) {
    std::lock_guard lock(mutex_);
    auto& entry = entries_[name];
    if (!entry) entry = std::make_unique<Entry>();
    return *entry;
  }

  std::filesystem::path dir_;
  int max_size_;
  std::mutex mutex_;
  std::map<std::string, std::unique_ptr<Entry>> entries_;
};

}  // namespace

std::vector<std::string> ListImages(const std::filesystem::path& dir) {
  static const std::set<std::string> kExtensions = {".jpg",  ".jpeg", ".png", ".tif",
                                                    ".tiff", ".bmp",  ".pgm", ".ppm"};
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    ThrowError("{}: image directory does not exist", dir.string());
  }
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir, ec)) {
    if (!entry.is_regular_file()) continue;
    if (!kExtensions.count(ToLower(entry.path().extension().string()))) continue;
    // Lexical, so symlinked files keep the name they have in the folder.
    names.push_back(entry.path().lexically_relative(dir).generic_string());
  }
  if (ec) ThrowError("{}: cannot list images ({})", dir.string(), ec.message());
  std::sort(names.begin(), names.end());
  return names;
}

std::vector<ImagePair> ReadPairsFile(const std::filesystem::path& path,
                                     const std::vector<std::string>& known_names) {
  const std::string text = ReadFileToString(path);
  const std::unordered_set<std::string> known(known_names.begin(), known_names.end());
  std::vector<ImagePair> pairs;
  std::set<ImagePair> seen;
  int line_number = 0;
  for (const std::string& line : Split(text, '\n')) {
    ++line_number;
    const std::string_view trimmed = Trim(line);
    if (trimmed.empty() || trimmed.front() == '#') continue;
    const auto tokens = SplitWhitespace(trimmed);
    if (tokens.size() != 2) {
      ThrowError("{}:{}: expected 'NAME_A NAME_B', got {} fields", path.string(), line_number,
                 tokens.size());
    }
    for (const auto& name : tokens) {
      if (!known.empty() && !known.count(name)) {
        ThrowError("{}:{}: unknown image '{}'", path.string(), line_number, name);
      }
    }
    if (tokens[0] == tokens[1]) continue;
    const ImagePair key = std::minmax(tokens[0], tokens[1]);
    if (!seen.insert(key).second) continue;
    pairs.emplace_back(tokens[0], tokens[1]);
  }
  return pairs;
}

void WritePairsFile(const std::filesystem::path& path, const std::vector<ImagePair>& pairs,
                    const std::string& header) {
  std::string text = "# " + header + "\n";
  for (const auto& [a, b] : pairs) text += a + ' ' + b + '\n';
  WriteFileAtomically(path, text);
}

std::vector<ImagePair> ExhaustivePairs(const std::vector<std::string>& names) {
  std::vector<ImagePair> pairs;
  for (size_t i = 0; i < names.size(); ++i) {
    for (size_t j = i + 1; j < names.size(); ++j) pairs.emplace_back(names[i], names[j]);
  }
  return pairs;
}

std::vector<ImagePair> SequentialPairs(const std::vector<std::string>& names, int neighbours) {
  std::vector<ImagePair> pairs;
  for (size_t i = 0; i < names.size(); ++i) {
    for (size_t j = i + 1; j < names.size() && j <= i + neighbours; ++j) {
      pairs.emplace_back(names[i], names[j]);
    }
  }
  return pairs;
}

namespace {

// Runs work(k) for k in [0, count) on num_threads threads, ticking `bar`.
template <typename Work>
void ParallelFor(size_t count, int num_threads, ProgressBar* bar, const Work& work) {
  std::atomic<size_t> next{0};
  auto run = [&] {
    for (size_t k; (k = next++) < count;) {
      work(k);
      bar->Tick();
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < num_threads; ++t) threads.emplace_back(run);
  for (auto& t : threads) t.join();
}

}  // namespace

std::vector<ImagePair> SelectPairs(const std::filesystem::path& image_dir,
                                   const std::vector<std::string>& names,
                                   const MatchingOptions& options, PairSelectionSummary* summary) {
  const PairSelection selection = ParsePairSelection(options.pair_selection);
  const auto start = std::chrono::steady_clock::now();
  const auto finish = [&](std::vector<ImagePair> pairs, const char* method) {
    if (summary) {
      summary->method = method;
      summary->num_pairs = pairs.size();
      summary->seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
    return pairs;
  };
  const int n = static_cast<int>(names.size());
  if (selection.kind == PairSelection::Kind::kSequential) {
    return finish(SequentialPairs(names, selection.sequential_neighbours), "sequential");
  }
  if (selection.kind == PairSelection::Kind::kExhaustive ||
      (selection.kind == PairSelection::Kind::kAuto && n <= options.exhaustive_max_images)) {
    return finish(ExhaustivePairs(names), "exhaustive");
  }
  const int num_threads = ResolveThreadCount(options.num_threads);
  std::vector<SiftFeatures> features(n);
  {
    ProgressBar bar("retrieval features", n);
    ParallelFor(n, num_threads, &bar, [&](size_t i) {
      if (auto image = LoadMatchImage(image_dir, names[i], options.max_image_size)) {
        features[i] = ExtractSiftFeatures(image->image, options, 1024);
      }
    });
  }
  // Candidates: each image's most similar images by VLAD, both directions.
  std::vector<cv::Mat> descriptors;
  for (const SiftFeatures& f : features) descriptors.push_back(f.descriptors);
  size_t total_features = 0;
  for (const cv::Mat& d : descriptors) total_features += d.rows;
  if (total_features < 2) {
    spdlog::warn("pair selection: {} SIFT features in {} images, too few for retrieval; all pairs",
                 total_features, n);
    return finish(ExhaustivePairs(names), "exhaustive");
  }
  RetrievalOptions retrieval;
  retrieval.num_words = static_cast<int>(std::min<size_t>(retrieval.num_words, total_features));
  cv::Mat vlad;
  {
    const cv::Mat vocabulary = TrainVocabulary(descriptors, retrieval);
    for (const cv::Mat& d : descriptors) vlad.push_back(VladDescriptor(d, vocabulary));
  }
  std::set<std::pair<int, int>> candidate_set;
  const std::vector<std::vector<int>> nearest = NearestImages(vlad, options.retrieval_shortlist);
  for (int i = 0; i < n; ++i) {
    for (const int j : nearest[i]) candidate_set.insert(std::minmax(i, j));
  }
  const std::vector<std::pair<int, int>> candidates(candidate_set.begin(), candidate_set.end());
  // SIFT F inliers of every candidate pair's small feature sets rank the partners.
  std::vector<std::vector<std::pair<int, int>>> scores(n);  // (inliers, partner)
  std::mutex mutex;
  {
    ProgressBar bar("retrieval", candidates.size());
    MatchingOptions relaxed = options;
    relaxed.min_inliers = 8;
    relaxed.min_inlier_ratio = 0;
    ParallelFor(candidates.size(), num_threads, &bar, [&](size_t k) {
      const auto [i, j] = candidates[k];
      const auto geometry = EstimateTwoViewGeometry(features[i], features[j], relaxed);
      const int inliers = geometry.ok() ? static_cast<int>(geometry.inliers_a.size()) : 0;
      std::lock_guard lock(mutex);
      scores[i].emplace_back(inliers, j);
      scores[j].emplace_back(inliers, i);
    });
  }
  std::set<std::pair<int, int>> chosen;
  for (int i = 0; i < n; ++i) {
    auto& s = scores[i];
    std::sort(s.begin(), s.end(), std::greater<>());
    for (int k = 0; k < std::min<int>(options.pair_top_k, static_cast<int>(s.size())); ++k) {
      if (s[k].first > 0) chosen.insert(std::minmax(i, s[k].second));
    }
  }
  std::vector<ImagePair> pairs;
  for (const auto& [i, j] : chosen) pairs.emplace_back(names[i], names[j]);
  if (summary) summary->num_verified_candidates = candidates.size();
  return finish(std::move(pairs), "retrieval");
}

std::unique_ptr<DenseMatcher> CreateDenseMatcher(const MatchingOptions& options,
                                                 std::shared_ptr<FeatureCache> cache,
                                                 int num_threads,
                                                 std::shared_ptr<const KnownPairGeometries> known) {
  const MatcherName name = ParseMatcherName(options.matcher);
  if (name.kind == MatcherName::Kind::kTorchScript) {
    return CreateTorchScriptMatcher(name.path, num_threads);
  }
  auto matcher = std::make_unique<EpiPMMatcher>(options, std::move(cache));
  matcher->set_num_threads(num_threads);
  if (known) matcher->set_known_geometries(std::move(known));
  return matcher;
}

namespace {

// The pairs the store does not hold yet; counts the others as skipped and
// removes temporaries that killed runs left behind.
std::vector<ImagePair> PairsToMatch(const std::vector<ImagePair>& pairs, const MatchStore& store,
                                    MatchSummary* summary) {
  summary->num_pairs = static_cast<int>(pairs.size());
  std::vector<ImagePair> todo;
  for (const auto& pair : pairs) {
    if (store.Contains(pair.first, pair.second)) {
      ++summary->num_skipped;
    } else {
      todo.push_back(pair);
    }
  }
  if (summary->num_skipped > 0) {
    spdlog::info("matching: {} of {} pairs already stored, skipped", summary->num_skipped,
                 summary->num_pairs);
  }
  if (const size_t removed = store.RemoveAbandonedTemporaries(std::chrono::minutes(10))) {
    spdlog::info("matching: removed {} temporary files of killed runs", removed);
  }
  return todo;
}

// With pairs in parallel OpenCV's own threads add little, and they make
// results depend on scheduling: a parallel_for_ entered while another worker
// is inside one runs inline, and the edge-aware interpolator's smoothing
// rounds differently with another stripe split (2 of 28 Herz-Jesus pairs
// differed between two runs at --threads 2).
class ScopedOpenCvThreads {
 public:
  explicit ScopedOpenCvThreads(bool sequential) {
    if (sequential) cv::setNumThreads(0);
  }
  ~ScopedOpenCvThreads() { cv::setNumThreads(saved_); }
  ScopedOpenCvThreads(const ScopedOpenCvThreads&) = delete;
  ScopedOpenCvThreads& operator=(const ScopedOpenCvThreads&) = delete;

 private:
  int saved_ = cv::getNumThreads();
};

// Sub-pixel outcomes over all pairs: refined; kept because of no affine map,
// left window, aperture, low ZNCC.
struct SubpixelCounts {
  std::array<std::atomic<long>, 5> counts{};

  void Add(const SubpixelStats& stats) {
    counts[0] += stats.refined;
    counts[1] += stats.no_affine;
    counts[2] += stats.left_window;
    counts[3] += stats.aperture;
    counts[4] += stats.low_zncc;
  }
  void Log(int max_image_size) const {
    long total = 0;
    for (const auto& count : counts) total += count;
    if (total == 0) return;
    spdlog::info(
        "matching: {} of {} matches refined to sub-pixel at {} px (kept: {} without a local "
        "affine map, {} left the window, {} aperture, {} low ZNCC)",
        counts[0].load(), total, max_image_size, counts[1].load(), counts[2].load(),
        counts[3].load(), counts[4].load());
  }
};

// What the workers of MatchImages share.
struct PairMatching {
  const MatchingOptions& options;
  ImageCache images;
  ImageCache fine_images;
  SubpixelOptions subpixel;
  SubpixelCounts subpixel_counts;

  PairMatching(const std::filesystem::path& image_dir, const MatchingOptions& options)
      : options(options), images(image_dir, options.max_image_size),
        fine_images(image_dir, options.subpixel_max_image_size) {
    subpixel.window_radius = options.subpixel_window_radius;
    subpixel.min_zncc = options.subpixel_min_zncc;
  }

  // Dense matching, sampling and the sub-pixel step of one pair; a failed
  // pair carries its reason.
  PairMatches Match(DenseMatcher& matcher, const std::string& name_a, const std::string& name_b) {
    PairMatches result;
    result.name_a = name_a;
    result.name_b = name_b;
    const auto a = images.Get(name_a);
    const auto b = images.Get(name_b);
    if (!a || !b) {
      result.failure =
          fmt::format("pair failed: image '{}' could not be read", a ? name_b : name_a);
      return result;
    }
    const DenseWarp warp = matcher.Match(*a, *b);
    if (!warp.ok()) {
      result.failure = warp.failure;
      return result;
    }
    result.matches =
        SampleMatches(warp, MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
    if (result.matches.empty()) result.failure = "pair failed: no verified matches";
    if (options.subpixel_max_image_size > 0 && !result.matches.empty()) {
      const auto fine_a = fine_images.Get(name_a), fine_b = fine_images.Get(name_b);
      if (fine_a && fine_b) {
        subpixel_counts.Add(RefineMatchesSubpixel(
            warp, MakeSubpixelImage(fine_a->image, warp.original_a),
            MakeSubpixelImage(fine_b->image, warp.original_b), subpixel, &result.matches));
      }
    }
    return result;
  }
};

}  // namespace

MatchSummary MatchImages(const std::filesystem::path& image_dir,
                         const std::vector<std::string>& names, const std::vector<ImagePair>& pairs,
                         const MatchingOptions& options, const MatchStore& store,
                         std::shared_ptr<const KnownPairGeometries> known) {
  options.Check();
  (void)names;  // Pairs name the images; kept for callers that validate names.
  MatchSummary summary;
  const std::vector<ImagePair> todo = PairsToMatch(pairs, store, &summary);
  if (todo.empty()) return summary;

  // Pairs in parallel; any threads left over go to OpenMP inside a pair. A
  // learned matcher runs one pair at a time with all threads in LibTorch (one
  // model in memory).
  const bool learned = ParseMatcherName(options.matcher).kind != MatcherName::Kind::kEpiPM;
  const int num_threads = ResolveThreadCount(options.num_threads);
  const int workers =
      learned ? 1 : std::max(1, std::min<int>(num_threads, static_cast<int>(todo.size())));
  const int inner_threads = std::max(1, num_threads / workers);
  const ScopedOpenCvThreads opencv_threads(workers > 1);
  PairMatching matching(image_dir, options);
  auto features = std::make_shared<FeatureCache>();
  // Load the model up front so a bad model file fails before any pair runs.
  std::vector<std::unique_ptr<DenseMatcher>> matchers;
  for (int t = 0; t < workers; ++t) {
    matchers.push_back(CreateDenseMatcher(options, features, inner_threads, known));
  }
  ProgressBar bar("matching", todo.size());
  std::atomic<size_t> next{0};
  std::atomic<int> failed{0};
  std::atomic<size_t> total_matches{0};
  std::mutex reasons_mutex;
  FailureTally failure_tally;
  std::mutex error_mutex;
  std::string first_error;
  std::atomic<int> next_matcher{0};
  auto work = [&] {
    DenseMatcher& matcher = *matchers[next_matcher++];
    for (size_t k; (k = next++) < todo.size();) {
      const auto& [name_a, name_b] = todo[k];
      try {
        const PairMatches result = matching.Match(matcher, name_a, name_b);
        if (!result.ok()) {
          // Exhaustive pairs of a wide-baseline set fail by the dozen; each
          // goes to the debug log, a summary by reason follows at the end.
          spdlog::debug("{} - {}: {}", name_a, name_b, result.failure);
          ++failed;
          std::lock_guard lock(reasons_mutex);
          failure_tally.Add(result.failure);
        }
        total_matches += result.matches.size();
        store.Write(result);
        bar.SetStatus(fmt::format("{} matches", total_matches.load()));
      } catch (const std::exception& e) {
        // Storage errors (disk full, permissions) are not per-pair failures.
        std::lock_guard lock(error_mutex);
        if (first_error.empty()) first_error = e.what();
        next = todo.size();
      }
      bar.Tick();
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < workers; ++t) threads.emplace_back(work);
  for (auto& t : threads) t.join();
  bar.Finish();
  if (!first_error.empty()) throw Error(first_error);
  matching.subpixel_counts.Log(options.subpixel_max_image_size);
  if (failed > 0) {
    spdlog::info("matching: {} of {} pairs failed ({}); --log-level debug lists each pair",
                 failed.load(), todo.size(), failure_tally.Summary());
  }
  summary.num_computed = static_cast<int>(todo.size());
  summary.num_failed = failed;
  summary.num_matches = total_matches;
  return summary;
}

}  // namespace densesfm
