#pragma once
// Elements by id with stable references, iterated in ascending id order, that
// also remember the order in which they were inserted. Readers insert in file
// order, so writers can reproduce a COLMAP binary model record for record
// (COLMAP writes its hash maps in no particular order).

#include <algorithm>
#include <cstdint>
#include <map>
#include <unordered_map>
#include <utility>
#include <vector>

namespace densesfm {

template <typename Id, typename T>
class IdMap {
 public:
  using Map = std::map<Id, T>;

  typename Map::const_iterator begin() const { return items_.begin(); }
  typename Map::const_iterator end() const { return items_.end(); }
  typename Map::iterator begin() { return items_.begin(); }
  typename Map::iterator end() { return items_.end(); }
  size_t size() const { return items_.size(); }
  bool empty() const { return items_.empty(); }
  bool contains(Id id) const { return items_.count(id) > 0; }
  const T& at(Id id) const { return items_.at(id); }
  T& at(Id id) { return items_.at(id); }
  const T* find(Id id) const {
    const auto it = items_.find(id);
    return it == items_.end() ? nullptr : &it->second;
  }
  T* find(Id id) {
    const auto it = items_.find(id);
    return it == items_.end() ? nullptr : &it->second;
  }

  // Inserts or replaces; a replaced element keeps its original position.
  T& insert(Id id, T value) {
    auto [it, inserted] = items_.insert_or_assign(id, std::move(value));
    if (inserted) sequence_[id] = next_sequence_++;
    return it->second;
  }
  bool erase(Id id) {
    sequence_.erase(id);
    return items_.erase(id) > 0;
  }
  void clear() {
    items_.clear();
    sequence_.clear();
  }
  Id MaxId() const { return items_.empty() ? Id{0} : items_.rbegin()->first; }

  // Ids in insertion order.
  std::vector<Id> InsertionOrder() const {
    std::vector<std::pair<uint64_t, Id>> order;
    order.reserve(sequence_.size());
    for (const auto& [id, seq] : sequence_) order.emplace_back(seq, id);
    std::sort(order.begin(), order.end());
    std::vector<Id> ids;
    ids.reserve(order.size());
    for (const auto& entry : order) ids.push_back(entry.second);
    return ids;
  }

 private:
  Map items_;
  std::unordered_map<Id, uint64_t> sequence_;
  uint64_t next_sequence_ = 0;
};

}  // namespace densesfm
